"""A local plugin with one small, real part of every kind, for registry and recipe tests.

It is registered through `load_registry(extra_plugins=[toy_plugins])`, the same hook calls an
installed plugin's module gets.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from foci_core import hookimpl
from foci_core.geometry.se3 import Pose
from foci_core.parts import interfaces
from foci_core.parts.config import (
    EmbodimentConfig,
    GoalHeadConfig,
    GroundingConfig,
    PlannerConfig,
    PointCloudEncoderConfig,
    PolicyConfig,
    PoseEstimatorConfig,
    SegmenterConfig,
    SimulatorConfig,
    TextEncoderConfig,
)
from foci_core.types import GRIPPER, Grounded, InteractionKind, InteractionSegment, PoseEstimate, SubtaskSpec, TaskSpec


class WindowConfig(SegmenterConfig):
    frames: int = Field(15, ge=1)


class WindowSegmenter(interfaces.Segmenter):
    """Last N frames before each subtask end (toy)."""

    config_class = WindowConfig

    def segment(self, demo, task):
        out, prev = [], 0
        for i, (spec, t_g) in enumerate(zip(task.subtasks, demo.subtask_ends)):
            out.append(
                InteractionSegment(
                    i,
                    spec.kind,
                    spec.source,
                    spec.target,
                    spec.instruction,
                    max(prev, t_g - self.config.frames),
                    t_g,
                    [],
                    "window",
                )
            )
            prev = t_g
        return out


class ToyGroundingConfig(GroundingConfig):
    height: float = 0.0


class ToyGrounding(interfaces.Grounding):
    """Points above a height go to the first task object, the rest are the scene (toy)."""

    def ground(self, frame, robot, task, models):
        above = frame.points[:, 2] > self.config.height
        first = task.objects[0]
        return Grounded(
            clouds={first: frame.points[above]}, colors=None, robot_cloud=None, scene_cloud=frame.points[~above]
        )


class ToyEstimatorConfig(PoseEstimatorConfig):
    pass


class ToyEstimator(interfaces.PoseEstimator):
    """Privileged pose (toy)."""

    def estimate(self, observation, name, mesh=None):
        return PoseEstimate(observation.object_poses[name], 1.0)


class ToySimConfig(SimulatorConfig):
    camera_width: int = 64


class ToyTextConfig(TextEncoderConfig):
    dim: int = 8


class ToyText(interfaces.TextEncoder):
    """Bag of character codes (toy)."""

    @property
    def dim(self) -> int:
        return self.config.dim

    def encode(self, texts):
        out = np.zeros((len(texts), self.config.dim), np.float32)
        for i, t in enumerate(texts):
            for j, c in enumerate(t):
                out[i, j % self.config.dim] += ord(c) / 1000
        return out


class ToyEmbodiment(interfaces.Embodiment):
    """Identity gripper (toy)."""

    @property
    def tcp_offset(self) -> Pose:
        return Pose()


TOY_TASK = TaskSpec(
    name="toy-stack",
    suite="toy",
    env_id="Toy-v0",
    description="stack a toy cube",
    subtasks=(
        SubtaskSpec(InteractionKind.GOI, GRIPPER, "cube", "grasp the cube", "close"),
        SubtaskSpec(InteractionKind.OOI, "cube", "base", "put the cube on the base", "open"),
    ),
    objects=("cube", "base"),
)


class _Unbuildable:
    """Registered only for listing tests: building it is a plugin fault (not a Part)."""

    def __init__(self, config):
        self.config = config


@hookimpl
def foci_register_simulator(register):
    register("toy-sim", _Unbuildable, config=ToySimConfig, summary="toy simulator")


@hookimpl
def foci_register_task(register):
    register(TOY_TASK, simulator="toy-sim")


@hookimpl
def foci_register_grounding(register):
    register("toy-ground", ToyGrounding, config=ToyGroundingConfig)


@hookimpl
def foci_register_segmenter(register):
    register("window", WindowSegmenter, config=WindowConfig, aliases={"window5": {"frames": 5}, "w": {}})


@hookimpl
def foci_register_pose_estimator(register):
    register("toy-gt", ToyEstimator, config=ToyEstimatorConfig)


@hookimpl
def foci_register_pointcloud_encoder(register):
    register("toy-points", _Unbuildable, config=PointCloudEncoderConfig)


@hookimpl
def foci_register_text_encoder(register):
    register("toy-text", ToyText, config=ToyTextConfig)


@hookimpl
def foci_register_goal_head(register):
    register("toy-head", _Unbuildable, config=GoalHeadConfig)


@hookimpl
def foci_register_planner(register):
    register("toy-planner", _Unbuildable, config=PlannerConfig)


@hookimpl
def foci_register_embodiment(register):
    register("toy-gripper", ToyEmbodiment, config=EmbodimentConfig)


@hookimpl
def foci_register_policy(register):
    register("toy-policy", "tests.toy_plugins:_Unbuildable", config=PolicyConfig)


TOY_RECIPE = {
    "name": "toy",
    "tasks": ["toy-stack"],
    "simulator": {"type": "toy-sim"},
    "grounding": "toy-ground",
    "segmenter": {"type": "window", "frames": 10},
    "pose_estimator": "toy-gt",
    "pointcloud_encoder": "toy-points",
    "text_encoder": {"type": "toy-text"},
    "goal_head": "toy-head",
    "planner": "toy-planner",
    "embodiment": "toy-gripper",
    "policy": "toy-policy",
}


@hookimpl
def foci_register_commands(app):
    @app.command("toy-hello")
    def toy_hello() -> None:
        """Say hello (toy)."""
        print("hello from the toy plugin")


@hookimpl
def foci_doctor_checks(probe_devices):
    from foci_core.plugins.doctor import Check

    return [Check("toy device", True, "probed" if probe_devices else "not probed")]


@hookimpl
def foci_run_versions():
    return {"toy-lib": "1.0"}
