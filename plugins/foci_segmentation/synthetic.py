"""Synthetic pick-and-insert demos with known change points, for tests and benchmarks.

Each demo has two subtasks: a GOI (gripper -> peg, ends when the gripper closes) and an OOI
(peg -> box, ends when it opens). Each subtask is a fast transport (speed ramps up over a few
frames, the gripper turns) that switches at a known frame to a slow, straight, non-turning
interaction phase, like a scripted expert's approach and insertion. Scene layout, start pose and
phase lengths are drawn from a `numpy.random.Generator`, so a seed fixes everything.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from foci_core.geometry.se3 import Pose
from foci_core.types import Demo, InteractionKind, SubtaskSpec, TaskSpec

TASK = TaskSpec(
    name="synthetic-peg-insert",
    suite="synthetic",
    env_id="none",
    description="Pick a peg and insert it into a box (synthetic kinematics, no physics)",
    subtasks=(
        SubtaskSpec(InteractionKind.GOI, "gripper", "peg", "grasp the peg", "close"),
        SubtaskSpec(InteractionKind.OOI, "peg", "box", "insert the peg into the box", "open"),
    ),
    objects=("peg", "box"),
)

_DOWN = np.diag([1.0, -1.0, -1.0])  # TCP z pointing down at the table
_GRASP_IN_PEG = Pose.from_rt(_DOWN, [0.0, 0.0, 0.0])  # TCP at the peg's centre
_INSERTED_IN_BOX = Pose.from_rt(np.eye(3), [0.0, 0.0, 0.02])  # peg pose in the box when done


@dataclass(frozen=True)
class SyntheticTruth:
    onsets: tuple[int, ...]  # frame each slow interaction phase leaves from
    goals: tuple[int, ...]  # t_g of each subtask


def _rz(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _transport_profile(frames: int, ramp: int) -> np.ndarray:
    """Progress in [0, 1] over `frames` steps: speed ramps up over `ramp` steps, then constant."""
    speed = np.minimum(np.arange(1, frames + 1) / ramp, 1.0)
    progress = np.cumsum(speed)
    return progress / progress[-1]


def _move(a: Pose, b: Pose, progress: np.ndarray) -> Pose:
    return a.interpolate(b, progress)


def synthetic_demo(
    rng: np.random.Generator,
    seed: int = 0,
    noise_m: float = 2e-4,
    noise_rad: float = 1e-3,
    transport: tuple[int, int] = (50, 80),
    interaction: tuple[int, int] = (25, 40),
) -> tuple[Demo, SyntheticTruth]:
    """One demo; `transport` / `interaction` bound each phase's frames (drawn per subtask)."""
    peg = Pose.from_rt(_rz(rng.uniform(-np.pi, np.pi)), [rng.uniform(-0.1, 0.1), rng.uniform(-0.3, -0.1), 0.02])
    box = Pose.from_rt(_rz(rng.uniform(-np.pi / 2, np.pi / 2)), [rng.uniform(-0.1, 0.1), rng.uniform(0.1, 0.3), 0.0])
    start = Pose.from_rt(
        _rz(rng.uniform(-1.0, 1.0)) @ _DOWN, [rng.uniform(-0.2, 0.2), rng.uniform(-0.1, 0.1), rng.uniform(0.3, 0.45)]
    )
    lift = Pose.from_rt(translation=[0.0, 0.0, 0.06])
    grasp = peg @ _GRASP_IN_PEG
    pre_grasp = lift @ grasp
    peg_goal = box @ _INSERTED_IN_BOX
    insert = peg_goal @ _GRASP_IN_PEG
    pre_insert = lift @ insert

    t_a, t_b = int(rng.integers(*transport)), int(rng.integers(*interaction))  # GOI transport, approach
    t_c, t_d = int(rng.integers(*transport)), int(rng.integers(*interaction))  # OOI transport, insertion
    hold = 5  # frames still while the gripper closes / after it opens
    slow = lambda n: np.arange(1, n + 1) / n  # noqa: E731  (constant slow speed)
    pieces = [
        Pose(start.matrix[None]),
        _move(start, pre_grasp, _transport_profile(t_a, 6)),
        _move(pre_grasp, grasp, slow(t_b)),
        _move(grasp, grasp, np.zeros(hold)),
        _move(grasp, pre_insert, _transport_profile(t_c, 6)),
        _move(pre_insert, insert, slow(t_d)),
        _move(insert, insert, np.zeros(hold)),
    ]
    tcp = Pose(np.concatenate([p.matrix for p in pieces]))
    n = len(tcp)
    # frame k's speed is the step k -> k+1, so a phase "starts" at the frame where it leaves from
    onset_goi = t_a  # pre-grasp reached
    goal_goi = onset_goi + t_b  # grasp reached: the last frame before the gripper closes
    onset_ooi = goal_goi + hold + t_c  # pre-insert reached
    goal_ooi = onset_ooi + t_d  # inserted: the last frame before the gripper opens

    noise = Pose.from_axis_angle(rng.normal(0.0, noise_rad, (n, 3)), rng.normal(0.0, noise_m, (n, 3)))
    tcp = tcp @ noise
    closed = np.zeros(n, dtype=bool)
    closed[goal_goi + 1 : goal_ooi + 1] = True
    peg_track = Pose(np.broadcast_to(peg.matrix, (n, 4, 4)).copy())
    held = slice(goal_goi, goal_ooi + 1)
    peg_track.matrix[held] = (tcp[held] @ _GRASP_IN_PEG.inv()).matrix
    peg_track.matrix[goal_ooi + 1 :] = peg_track.matrix[goal_ooi]
    box_track = Pose(np.broadcast_to(box.matrix, (n, 4, 4)).copy())
    demo = Demo(
        task=TASK.name,
        seed=seed,
        tcp_poses=tcp,
        gripper_closed=closed,
        qpos=np.zeros((n, 7)),
        object_poses={"peg": peg_track, "box": box_track},
        subtask_ends=[goal_goi, goal_ooi],
        observations={},
        success=True,
        meta={"synthetic": True},
    )
    return demo, SyntheticTruth((onset_goi, onset_ooi), (goal_goi, goal_ooi))


def synthetic_demos(count: int, seed: int = 0, **kwargs) -> tuple[list[Demo], list[SyntheticTruth]]:
    rng = np.random.default_rng(seed)
    out = [synthetic_demo(rng, seed=seed * 1000 + i, **kwargs) for i in range(count)]
    return [d for d, _ in out], [t for _, t in out]
