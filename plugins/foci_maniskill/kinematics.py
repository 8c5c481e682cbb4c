"""Panda arm kinematics for the scripted experts: forward kinematics and damped-least-squares IK.

Deliberately small: the experts only need IK to key poses and joint interpolation between them.
Collision-aware planning belongs to the planner plugin.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from foci_core.se3 import Pose

ARM_DOF = 7
TCP_FRAME = "panda_hand_tcp"


class PandaKinematics:
    """FK/IK of the TCP in the world frame, for a robot base at `base_pose` (world)."""

    def __init__(self, urdf: Path, base_pose: Pose):
        self.model = pin.buildModelFromUrdf(str(urdf))
        self.data = self.model.createData()
        self.tcp_id = self.model.getFrameId(TCP_FRAME)
        self.base = np.asarray(base_pose.matrix, dtype=float).reshape(4, 4)
        self.base_inv = np.linalg.inv(self.base)
        self.lower = self.model.lowerPositionLimit[:ARM_DOF].copy()
        self.upper = self.model.upperPositionLimit[:ARM_DOF].copy()

    def _full(self, q_arm: np.ndarray) -> np.ndarray:
        q = np.zeros(self.model.nq)
        q[:ARM_DOF] = q_arm
        return q

    def fk(self, q_arm: np.ndarray) -> np.ndarray:
        """4x4 world pose of the TCP."""
        q = self._full(q_arm)
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.base @ self.data.oMf[self.tcp_id].homogeneous

    def ik(self, goal_world: np.ndarray, seed: np.ndarray, iterations: int = 200,
           pos_tol: float = 1e-4, rot_tol: float = 1e-3, damping: float = 1e-4) -> np.ndarray | None:
        """Joint positions within limits reaching `goal_world` (4x4), started from `seed`."""
        goal = pin.SE3(self.base_inv @ np.asarray(goal_world, dtype=float))
        q = self._full(np.clip(seed, self.lower, self.upper))
        for _ in range(iterations):
            pin.framesForwardKinematics(self.model, self.data, q)
            current = self.data.oMf[self.tcp_id]
            # Error in the local frame, expressed so that the local Jacobian applies directly.
            err_local = pin.log6(current.actInv(goal)).vector
            if np.linalg.norm(err_local[:3]) < pos_tol and np.linalg.norm(err_local[3:]) < rot_tol:
                return q[:ARM_DOF].copy()
            jac = pin.computeFrameJacobian(self.model, self.data, q, self.tcp_id, pin.LOCAL)[:, :ARM_DOF]
            step = jac.T @ np.linalg.solve(jac @ jac.T + damping * np.eye(6), err_local)
            norm = np.linalg.norm(step)
            if norm > 0.5:  # keep steps small so the solution stays in the seed's branch
                step *= 0.5 / norm
            q[:ARM_DOF] = np.clip(q[:ARM_DOF] + step, self.lower, self.upper)
        return None
