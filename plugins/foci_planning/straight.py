"""The `straight` motion planner: a joint-space straight line to an IK solution, no collision
checking (a baseline)."""

from __future__ import annotations

import time

import numpy as np

from foci_core.geometry.se3 import Pose
from foci_core.types import PlanFailure, PlanningScene, PlanResult

from .config import StraightConfig
from .kinematic import LIMIT_SLACK, KinematicPlanner, typed_outcome


class StraightPlanner(KinematicPlanner):
    """Joint-space straight line to an IK solution; no collision checking (a baseline)."""

    config_class = StraightConfig

    @typed_outcome
    def plan_to_joints(
        self, start: np.ndarray, goal: np.ndarray, scene: PlanningScene | None = None, gripper_closed: bool = False
    ) -> PlanResult:
        t0 = time.perf_counter()
        q0 = self._start(start)
        q_goal = np.asarray(goal, dtype=np.float64).reshape(-1)
        if q_goal.shape != q0.shape or not self._kin().within_limits(q_goal, LIMIT_SLACK):
            return PlanResult.fail(
                PlanFailure.INVALID_INPUT,
                f"joint goal {np.round(q_goal, 4).tolist()} is not {q0.size} positions within the joint limits",
                time.perf_counter() - t0,
            )
        samples = self._retime(np.stack([q0, np.clip(q_goal, self.kin.lower, self.kin.upper)]))
        return PlanResult(True, self._trajectory(samples, gripper_closed), None, "", time.perf_counter() - t0)

    @typed_outcome
    def plan_to_pose(
        self, start: np.ndarray, goal: Pose, scene: PlanningScene | None = None, gripper_closed: bool = False
    ) -> PlanResult:
        t0 = time.perf_counter()
        q0 = self._start(start)
        q_goal = self.inverse_kinematics(goal, q0)
        if q_goal is None:
            return PlanResult.fail(PlanFailure.NO_IK, f"no IK solution for the goal {goal}", time.perf_counter() - t0)
        result = self.plan_to_joints(q0, q_goal, scene, gripper_closed)
        result.planning_time = time.perf_counter() - t0
        return result

    @typed_outcome
    def track(
        self, start: np.ndarray, waypoints: Pose, scene: PlanningScene | None = None, gripper_closed: bool = False
    ) -> PlanResult:
        t0 = time.perf_counter()
        q0 = self._start(start)
        qs, _ = self._track_joints(q0, waypoints)
        return PlanResult(
            True, self._trajectory(self._retime(qs, tracking=True), gripper_closed), None, "", time.perf_counter() - t0
        )
