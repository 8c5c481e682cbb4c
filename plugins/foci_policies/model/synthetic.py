"""Synthetic relational datasets of simple shapes, for tests and benchmarks of the model.

Every label follows from the objects' geometry, so a model that ignores the clouds cannot fit
them: a box is placed on top of another box (goal height = half the heights' sum, yaw along the
target's long side), a gripper grasps a box from above (depth from its height, fingers across
its short side). Each "observation" is a different single-view partial cloud of the same
objects, as the pipeline pairs observations at several time steps with one trajectory.
"""

from __future__ import annotations

import numpy as np

from foci_core.geometry.se3 import Pose, axis_angle_to_matrix
from foci_core.types import InteractionKind, TrainingSample

PLACE_INSTRUCTION = "place the block on top of the box"
GRASP_INSTRUCTION = "grasp the box from above"
BESIDE_INSTRUCTION = "put the block beside the cube"


def box_surface(size: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    """`count` points uniformly on the surface of a box of full extents `size`, centred at 0."""
    size = np.asarray(size, dtype=np.float64)
    areas = np.array([size[1] * size[2], size[0] * size[2], size[0] * size[1]]).repeat(2)
    face = rng.choice(6, size=count, p=areas / areas.sum())
    pts = rng.uniform(-0.5, 0.5, size=(count, 3)) * size
    axis = face // 2
    sign = np.where(face % 2 == 0, 0.5, -0.5)
    pts[np.arange(count), axis] = sign * size[axis]
    return pts


def partial_view(points: np.ndarray, rng: np.random.Generator, keep_min: float = 0.5) -> np.ndarray:
    """The points on the side facing a random view direction (a single camera's view)."""
    view = rng.normal(size=3)
    view[2] = abs(view[2])  # cameras look from above the table
    view /= np.linalg.norm(view)
    score = points @ view
    cut = np.quantile(score, 1.0 - rng.uniform(keep_min, 1.0))
    return points[score >= cut]


def gripper_cloud(count: int, rng: np.random.Generator, opening: float = 0.08) -> np.ndarray:
    """Two finger pads and a palm, in the TCP frame (z along the approach, y across the fingers)."""
    finger = np.array([0.02, 0.01, 0.045])
    palm = np.array([0.03, opening + 0.02, 0.02])
    n = count // 3
    left = box_surface(finger, n, rng) + [0, opening / 2, -0.0225]
    right = box_surface(finger, n, rng) + [0, -opening / 2, -0.0225]
    top = box_surface(palm, count - 2 * n, rng) + [0, 0, -0.055]
    return np.concatenate([left, right, top])


def _yaw(angle: float) -> np.ndarray:
    return axis_angle_to_matrix(np.array([0.0, 0.0, angle]))


def _approach(goal: Pose, horizon: int, lift: float) -> Pose:
    """n poses descending onto the goal along the target's z axis, the goal last."""
    offsets = lift * np.arange(horizon - 1, -1, -1, dtype=np.float64)
    m = np.repeat(goal.matrix[None], horizon, axis=0)
    m[:, 2, 3] += offsets
    return Pose(m)


def _seen_views(
    task: str,
    kind: InteractionKind,
    instruction: str,
    source: np.ndarray,
    target: np.ndarray,
    traj: Pose,
    observations: int,
    rng: np.random.Generator,
) -> list[TrainingSample]:
    """One sample per observation of the same interaction: each a partial view of both clouds."""
    return [
        TrainingSample(
            task=task,
            kind=kind,
            instruction=instruction,
            source_cloud=partial_view(source, rng),
            target_cloud=partial_view(target, rng),
            rel_traj=traj,
            source_in_target=traj[0],
        )
        for _ in range(observations)
    ]


def place_on_top(
    num_objects: int, observations: int, seed: int, horizon: int = 3, points: int = 512, task: str = "synthetic-stack"
) -> list[TrainingSample]:
    """OOI samples: a block placed on boxes of random sizes; several views per box."""
    rng = np.random.default_rng(seed)
    block = np.array([0.04, 0.025, 0.03])
    out = []
    for i in range(num_objects):
        # Long side along x for every other box, along y for the rest; at least 1.5 times the
        # short side, so the yaw label is decided by the shape and not by a few millimetres.
        long_side, short_side = rng.uniform(0.09, 0.16), rng.uniform(0.03, 0.06)
        along_x = i % 2 == 0
        size = np.array(
            [long_side, short_side, rng.uniform(0.02, 0.16)]
            if along_x
            else [short_side, long_side, rng.uniform(0.02, 0.16)]
        )
        yaw = 0.0 if along_x else np.pi / 2
        goal = Pose.from_rt(_yaw(yaw), [0.0, 0.0, size[2] / 2 + block[2] / 2])
        traj = _approach(goal, horizon, 0.03)
        src_full, tgt_full = box_surface(block, points, rng), box_surface(size, points, rng)
        out += _seen_views(task, InteractionKind.OOI, PLACE_INSTRUCTION, src_full, tgt_full, traj, observations, rng)
    return out


def grasp_from_above(
    num_objects: int, observations: int, seed: int, horizon: int = 3, points: int = 512, task: str = "synthetic-stack"
) -> list[TrainingSample]:
    """GOI samples: the gripper (source) grasps boxes of random sizes from above."""
    rng = np.random.default_rng(seed)
    down = axis_angle_to_matrix(np.array([np.pi, 0.0, 0.0]))  # TCP z pointing down
    out = []
    for _ in range(num_objects):
        size = np.array([rng.uniform(0.03, 0.07), rng.uniform(0.03, 0.07), rng.uniform(0.03, 0.10)])
        # Fingers (TCP y) close across the box's shorter horizontal side.
        yaw = np.pi / 2 if size[0] < size[1] else 0.0
        goal = Pose.from_rt(_yaw(yaw) @ down, [0.0, 0.0, size[2] / 2 - min(0.02, size[2] / 3)])
        traj = _approach(goal, horizon, 0.04)
        src_full, tgt_full = gripper_cloud(points, rng), box_surface(size, points, rng)
        out += _seen_views(task, InteractionKind.GOI, GRASP_INSTRUCTION, src_full, tgt_full, traj, observations, rng)
    return out


def two_goal_modes(
    count: int, seed: int, offset: float = 0.06, horizon: int = 3, points: int = 256
) -> list[TrainingSample]:
    """OOI samples with one and the same scene and two equally valid goals: the block beside the
    cube at +x or at -x (alternating). A regressor must collapse between the two."""
    rng = np.random.default_rng(seed)
    cube, block = np.full(3, 0.05), np.array([0.03, 0.03, 0.03])
    src, tgt = box_surface(block, points, rng), box_surface(cube, points, rng)
    out = []
    for i in range(count):
        side = 1.0 if i % 2 == 0 else -1.0
        goal = Pose.from_rt(np.eye(3), [side * offset, 0.0, 0.0])
        out.append(
            TrainingSample(
                task="synthetic-beside",
                kind=InteractionKind.OOI,
                instruction=BESIDE_INSTRUCTION,
                source_cloud=src,
                target_cloud=tgt,
                rel_traj=_approach(goal, horizon, 0.03),
            )
        )
    return out
