"""Straight-move chains for the scripted experts: pick, before moving, the joint configuration
from which a sequence of straight TCP moves can be followed, then go there by a free path.

`Mover.move_free` takes the IK solution needing the least joint travel, which is right for one
pose but can sit on an IK branch from which the straight moves that follow (down onto a grasp,
along a hook's arm) jump between branches part way. These helpers look along the whole chain
first.
"""

from __future__ import annotations

from itertools import pairwise

import numpy as np

from foci_core.geometry.se3 import Pose
from foci_core.types import JointTrajectory

from .motion import JOINT_LIMIT_MARGIN, ExpertFailure, Mover


def _seeds(mv: Mover) -> list[np.ndarray]:
    """IK seeds: the arm as it is, and with its wrist turned by quarters."""
    seeds = [mv.q]
    for turn in (np.pi / 2, -np.pi / 2, np.pi, -np.pi):
        turned = mv.q.copy()
        turned[6] += turn
        seeds.append(turned)
    return seeds


def chain_start(mv: Mover, tcps: list[np.ndarray], step: float = 0.005) -> np.ndarray | None:
    """A joint configuration at the 4x4 TCP pose `tcps[0]`, clear of the joint limits, from
    which straight moves through the rest of `tcps` follow without an IK branch jump (steps of
    `step` m, each joint moving at most half what `Mover.move` allows); None if there is none."""
    lower, upper = mv.sim.joint_limits()
    for seed in _seeds(mv):
        q0 = mv.planner.inverse_kinematics(Pose(tcps[0]), seed)
        if q0 is None or np.min(np.minimum(q0 - lower, upper - q0)) < JOINT_LIMIT_MARGIN:
            continue
        if _follows(mv, q0, tcps, step):
            return q0
    return None


def _follows(mv: Mover, q: np.ndarray, tcps: list[np.ndarray], step: float) -> bool:
    for a, b in pairwise(tcps):
        pa, pb = Pose(a), Pose(b)
        n = max(2, int(np.ceil(float(pa.distance(pb)[0]) / step)))
        for t in np.linspace(0.0, 1.0, n + 1)[1:]:
            sol = mv.planner.inverse_kinematics(pa.interpolate(pb, t), q)
            if sol is None or np.max(np.abs(sol - q)) > mv.max_joint_step / 2:
                return False
            q = sol
    return True


def move_free_to(mv: Mover, q_goal: np.ndarray, closed: bool) -> None:
    """A collision-free path to the joint configuration `q_goal` (with what the hand holds)."""
    result = mv.planner.plan_to_joints(mv.q, q_goal, mv._scene(), gripper_closed=closed)
    if not result.success:
        raise ExpertFailure(f"no free path to {np.round(q_goal, 2)}: {result.failure.value} {result.message}".strip())
    traj = result.trajectory
    mv.sim.execute(JointTrajectory(traj.positions, np.full(len(traj.positions), closed), traj.dt))


def free_then_straight(mv: Mover, tcps: list[np.ndarray], closed: bool) -> bool:
    """Go by a free path to `tcps[0]` in the configuration from which the straight moves through
    the rest follow (see `chain_start`); False, not moving, if there is none."""
    start = chain_start(mv, tcps)
    if start is None:
        return False
    move_free_to(mv, start, closed)
    return True
