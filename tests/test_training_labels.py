"""A training label that teaches nothing is said at training, in one line naming the demo and the
subtask: an object the pose estimator finds in none of the observations before the segment, and
a segment in which the source does not move relative to its target."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from foci_core.errors import FociError
from foci_core.geometry.se3 import Pose
from foci_core.parts.privileged import GT_POSE, granted
from foci_core.plugins.registry import get_registry
from foci_core.types import GRIPPER, Demo, InteractionKind, SubtaskSpec, TaskSpec
from foci_perception.synthetic import cube, look_at_camera, synthetic_observation
from foci_policies.samples import SampleBuilder

TASK = TaskSpec(
    name="toy-reach",
    suite="toy",
    env_id="Toy-v0",
    description="reach the cube",
    subtasks=(SubtaskSpec(InteractionKind.GOI, GRIPPER, "cube", "reach the cube", "none"),),
    objects=("cube",),
)
STEPS = 30


def _demo(tcp_heights: np.ndarray, seen: bool = True) -> Demo:
    obj, rng = cube(), np.random.default_rng(0)
    at = Pose.from_rt(None, np.array([0.0, 0.0, 0.02]))
    camera = look_at_camera([0.55, 0.0, 0.5], [-0.05, 0.0, 0.05], 160, 120, np.radians(55))
    tcp = Pose.from_rt(None, np.stack([np.zeros(STEPS), np.zeros(STEPS), tcp_heights], axis=1))
    observation = synthetic_observation({"cube": (obj.mesh, at)}, camera, 0.0, rng)
    observation = dataclasses.replace(observation, step=0, tcp_pose=tcp[0], gripper_closed=False, qpos=np.zeros(7))
    if not seen:  # the hand between camera and cube: no points of it
        observation = dataclasses.replace(observation, clouds={"cube": np.zeros((0, 3))})
    return Demo(
        task=TASK.name,
        seed=3,
        tcp_poses=tcp,
        gripper_closed=np.zeros(STEPS, bool),
        qpos=np.zeros((STEPS, 7)),
        object_poses={"cube": Pose(np.repeat(at.matrix[None], STEPS, 0))},
        subtask_ends=[STEPS - 1],
        observations={0: observation},
        success=True,
        meshes={"cube": obj.mesh},
    )


def _samples(demo: Demo):
    registry = get_registry()
    builder = SampleBuilder(
        registry.build("segmenter", "fixed10"),
        registry.build("pose_estimator", "gt"),
        lambda name: None,
        horizon=3,
        num_points=64,
        voxel_size=0.004,
        sampling="fps",
        gripper_points=64,
    )
    with granted({GT_POSE}):
        return builder.for_demo(demo, TASK)


def test_a_demo_that_reaches_gives_labels():
    samples = _samples(_demo(np.linspace(0.3, 0.05, STEPS)))
    assert len(samples) == 1 and samples[0].demo_seed == 3


def test_an_object_unseen_before_the_segment_is_said():
    with pytest.raises(FociError) as info:
        _samples(_demo(np.linspace(0.3, 0.05, STEPS), seen=False))
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith("demo seed 3 of task 'toy-reach', subtask 0 (reach the cube): no training label")
    assert "unseen: 'cube' at step 0" in message


def test_a_segment_of_zero_motion_is_said():
    heights = np.concatenate([np.linspace(0.3, 0.05, STEPS - 12), np.full(12, 0.05)])  # still for the last 12
    with pytest.raises(FociError) as info:
        _samples(_demo(heights))
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith("demo seed 3 of task 'toy-reach', subtask 0 (reach the cube): no training label")
    assert "its segment [19, 29] moves 'gripper' 0.0 mm" in message and "zero motion" in message
