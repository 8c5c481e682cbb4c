"""Straight-line TCP motions for the scripted experts: IK at every control step, then execution.

Every move starts from the arm's commanded joint target (not the measured state, which sags
under gravity and contact), so consecutive moves join without jumps.
"""

from __future__ import annotations

import numpy as np

from foci_core.se3 import Pose
from foci_core.types import JointTrajectory

from .kinematics import PandaKinematics


class ExpertFailure(RuntimeError):
    """The expert could not produce a motion (no IK on the path); the demo is a failure."""


class Mover:
    def __init__(self, sim, linear_speed: float = 0.25, angular_speed: float = 1.5,
                 max_joint_step: float = 0.15):
        self.sim = sim
        self.kin: PandaKinematics = sim.kinematics()
        self.linear_speed = linear_speed
        self.angular_speed = angular_speed
        self.max_joint_step = max_joint_step  # rad per control step; more means an IK branch flip

    @property
    def q(self) -> np.ndarray:
        return self.sim._held_target()

    def commanded_tcp(self) -> np.ndarray:
        return self.kin.fk(self.q)

    def move(self, goal: np.ndarray, speed: float | None = None, settle: int = 2,
             closed: bool | None = None) -> None:
        """Move the TCP along a straight line (slerp for rotation) to the 4x4 world pose `goal`."""
        closed = self.sim.gripper_closed() if closed is None else closed
        start = Pose(self.commanded_tcp())
        end = Pose(np.asarray(goal, float))
        dist, angle = start.distance(end)
        dt = self.sim.dt
        duration = max(float(dist) / (speed or self.linear_speed), float(angle) / self.angular_speed)
        n = max(2, int(np.ceil(duration / dt)))
        q = self.q
        path = []
        for t in np.linspace(0.0, 1.0, n + 1)[1:]:
            target = start.interpolate(end, t).matrix
            sol = self.kin.ik(target, q)
            if sol is None:
                raise ExpertFailure(f"no IK solution on the path to {np.round(end.translation, 3)}")
            if np.max(np.abs(sol - q)) > self.max_joint_step:
                raise ExpertFailure("IK branch jump on the path")
            path.append(sol)
            q = sol
        path.extend([q] * settle)
        self.sim.execute(JointTrajectory(np.array(path), np.full(len(path), closed), dt))

    def move_free(self, goal: np.ndarray, settle: int = 2, closed: bool | None = None) -> None:
        """Move in joint space (straight in q) to the 4x4 TCP pose `goal`: for moves through free
        space, where the wrist may have to turn further than a Cartesian path allows."""
        closed = self.sim.gripper_closed() if closed is None else closed
        q0 = self.q
        seeds = [q0]
        for turn in (np.pi / 2, -np.pi / 2, np.pi, -np.pi):
            s = q0.copy()
            s[6] += turn
            seeds.append(s)
        solutions = [sol for sol in (self.kin.ik(goal, s, iterations=400) for s in seeds) if sol is not None]
        if not solutions:
            raise ExpertFailure(f"no IK solution for {np.round(np.asarray(goal)[:3, 3], 3)}")
        q1 = min(solutions, key=lambda sol: float(np.max(np.abs(sol - q0))))
        n = max(2, int(np.ceil(np.max(np.abs(q1 - q0)) / (self.sim.config.max_joint_speed * self.sim.dt))))
        path = [q0 + (q1 - q0) * t for t in np.linspace(0.0, 1.0, n + 1)[1:]] + [q1] * settle
        self.sim.execute(JointTrajectory(np.array(path), np.full(len(path), closed), self.sim.dt))

    def gripper(self, closed: bool, steps: int | None = None) -> None:
        self.sim.set_gripper(closed, steps)


def top_down_grasp(center: np.ndarray, closing: np.ndarray, reference_x: np.ndarray) -> np.ndarray:
    """TCP pose at `center` approaching straight down, fingers closing along ±`closing`.

    Of the two signs of the closing axis, takes the one whose TCP x axis is nearer `reference_x`
    (the current TCP's), so the wrist turns as little as possible.
    """
    approach = np.array([0.0, 0.0, -1.0])
    closing = np.asarray(closing, float).copy()
    closing[2] = 0.0
    closing /= np.linalg.norm(closing)
    x = np.cross(closing, approach)
    if x @ reference_x < 0:
        closing, x = -closing, -x
    m = np.eye(4)
    m[:3, :3] = np.stack([x, closing, approach], axis=1)
    m[:3, 3] = center
    return m


def best_box_axis(rotation: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Of a box's horizontal face axes (±x, ±y of `rotation`), the one nearest `reference`."""
    axes = [rotation[:, 0], rotation[:, 1], -rotation[:, 0], -rotation[:, 1]]
    axes = [a for a in axes if abs(a[2]) < 0.5]
    return max(axes, key=lambda a: float(a @ reference))


def translated(pose: np.ndarray, offset) -> np.ndarray:
    out = np.array(pose, float)
    out[:3, 3] += np.asarray(offset, float)
    return out
