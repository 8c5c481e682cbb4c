"""The recipe's grounding applied to everything a policy or estimator sees.

A simulator's observation carries the camera's raw frame (`Observation.frame`: every valid
pixel's world point and colour) and, as privileged ground truth, its own render-id cut of it.
The `Grounder` replaces that cut with what the recipe's grounding part finds in the frame, for
the live observations of the guarded simulator (`foci_core.parts.privileged.GuardedSimulator`) and for
the observations recorded in demos, so a policy trains and runs on the same grounding.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from foci_core.errors import DataFileError, PluginError
from foci_core.geometry.se3 import Pose
from foci_core.parts.privileged import GT_MASKS
from foci_core.types import Demo, Grounded, Mesh, Observation, RobotDescription, RobotState, TaskSpec


class _SimulatorModels(Mapping):
    """Task object -> its model from the simulator (None for a marker), each read once, when a
    grounding first asks for it (a grounding that reads no model costs none)."""

    def __init__(self, simulator: Any, task: TaskSpec):
        self._simulator, self._task = simulator, task
        self._read: dict[str, Mesh | None] = {}

    def __getitem__(self, name: str) -> Mesh | None:
        if name not in self._task.objects:
            raise KeyError(name)
        if name not in self._read:
            self._read[name] = None if name in self._task.markers else self._simulator.object_mesh(name)
        return self._read[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._task.objects)

    def __len__(self) -> int:
        return len(self._task.objects)


def description_record(description: Any) -> dict[str, Any]:
    """A robot description as JSON-able data (for a demo's meta)."""
    if isinstance(description, RobotDescription):
        out = dataclasses.asdict(description)
        return {k: str(v) if isinstance(v, Path) else v for k, v in out.items()}
    return {k: str(v) if isinstance(v, Path) else v for k, v in dict(description).items()}


def description_from_record(record: Mapping[str, Any]) -> RobotDescription | dict[str, Path]:
    """The robot description `description_record` wrote."""
    names = {f.name for f in dataclasses.fields(RobotDescription)}
    if set(record) >= {"name", "urdf", "arm_joints", "tcp_frame"} and set(record) <= names:
        srdf = record.get("srdf")
        return RobotDescription(
            name=str(record["name"]),
            urdf=Path(record["urdf"]),
            srdf=Path(srdf) if srdf else None,
            arm_joints=tuple(record["arm_joints"]),
            tcp_frame=str(record["tcp_frame"]),
            gripper_links=tuple(record.get("gripper_links", ())),
            acceleration_limits=tuple(float(a) for a in record.get("acceleration_limits", ())),
            finger_joints=tuple(record.get("finger_joints", ())),
            joint_positions=tuple((str(j), float(v)) for j, v in record.get("joint_positions", ())),
        )
    return {k: Path(v) for k, v in record.items() if v}


def reads_render_ids(grounding: Any) -> bool:
    """Whether a grounding is (like `render-ids`) the renderer's own cut: the clouds a demo file
    recorded before frames were kept are then what it would find."""
    return GT_MASKS in grounding.privileged_reasons()


def frames_missing(demos: list[Demo], grounding: Any) -> str | None:
    """Why `demos` cannot be grounded by `grounding` (observations recorded without camera
    frames, before demo format 2), or None when they can."""
    if reads_render_ids(grounding):
        return None
    frameless = sum(o.frame is None for d in demos for o in d.observations.values())
    if not frameless:
        return None
    return (
        f"{frameless} recorded observations keep no camera frame (recorded before demo format 2), "
        f"which grounding '{type(grounding).__name__}' needs"
    )


class Grounder:
    """One grounding part, applied to a simulator's observations episode by episode and to the
    observations of recorded demos."""

    def __init__(self, grounding: Any):
        self.grounding = grounding
        self._task: TaskSpec | None = None
        self._models: Mapping[str, Mesh | None] = {}
        self._description: Any = None
        self._base: Pose | None = None

    def start(self, simulator: Any, task: TaskSpec) -> None:
        """A new episode of `task` on `simulator` (just reset): its models and the robot's."""
        self._task = task
        self._models = _SimulatorModels(simulator, task)
        self._description = simulator.robot_description()
        self._base = simulator.robot_base_pose()

    def observation(self, observation: Observation) -> Observation:
        """The observation with its clouds, colours, robot and scene points as the grounding
        finds them in its frame."""
        if self._task is None or self._base is None:
            raise PluginError("grounding: an observation before the episode started (reset first)")
        return self._grounded(observation, self._task, self._models, self._description, self._base)

    def demo(self, demo: Demo, task: TaskSpec, where: str = "the demo file") -> Demo:
        """The demo with each recorded observation grounded from its frame, in step order (a
        grounding that carries a held object between pictures sees them as they came)."""
        frameless = [step for step, o in demo.observations.items() if o.frame is None]
        if frameless:
            if reads_render_ids(self.grounding):
                return demo  # recorded before frames were kept: its clouds are the render-id cut
            raise DataFileError(
                f"{where}: demo {demo.seed} of '{demo.task}' was recorded without camera frames "
                f"(observations {sorted(frameless)}), which grounding "
                f"'{type(self.grounding).__name__}' needs; record the demos again"
            )
        models: dict[str, Mesh | None] = {n: (None if n in task.markers else demo.meshes.get(n)) for n in task.objects}
        record = demo.meta.get("robot_description")
        description = description_from_record(record) if record else {}
        base = Pose(demo.meta["robot_base_pose"]) if "robot_base_pose" in demo.meta else Pose()
        self.grounding.begin_episode(int(demo.seed))
        observations = {
            step: self._grounded(demo.observations[step], task, models, description, base)
            for step in sorted(demo.observations)
        }
        return dataclasses.replace(demo, observations=observations)

    def _grounded(
        self, observation: Observation, task: TaskSpec, models: Mapping[str, Mesh | None], description: Any, base: Pose
    ) -> Observation:
        if observation.frame is None:
            raise PluginError("grounding: the simulator gives no camera frame (Observation.frame) to ground")
        robot = RobotState(
            qpos=observation.qpos,
            tcp_pose=observation.tcp_pose,
            gripper_closed=observation.gripper_closed,
            description=description,
            base_pose=base,
            gripper_width=observation.gripper_width,
        )
        found = self.grounding.ground(observation.frame, robot, task, models)
        if not isinstance(found, Grounded):
            raise PluginError(
                f"grounding '{type(self.grounding).__name__}' returned {type(found).__name__}, "
                "not foci_core.types.Grounded"
            )
        return dataclasses.replace(
            observation,
            clouds=dict(found.clouds),
            colors=found.colors,
            robot_cloud=found.robot_cloud,
            scene_cloud=found.scene_cloud,
        )
