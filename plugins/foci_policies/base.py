"""What the built-in policies share: the recipe's parts they perceive, segment and move with."""

from __future__ import annotations

from foci_core.parts.interfaces import Embodiment, MotionPlanner, Policy, PoseEstimator, Segmenter, Simulator
from foci_core.parts.privileged import FAILURE_LABEL, LABELS, PLANNING_SCENE, SCORING

from .execution import Executor


class PlanningPolicy(Policy):
    """A policy that estimates poses with the recipe's estimator, cuts its demos with the
    recipe's segmenter and moves the arm with the recipe's planner and embodiment."""

    uses = ("segmenter", "pose_estimator", "planner", "embodiment")

    def __init__(self, config=None):
        super().__init__(config)
        self.segmenter: Segmenter | None = None
        self.pose_estimator: PoseEstimator | None = None
        self.planner: MotionPlanner | None = None
        self.embodiment: Embodiment | None = None
        self._executor: Executor | None = None

    def connect(
        self, *, segmenter: Segmenter, pose_estimator: PoseEstimator, planner: MotionPlanner, embodiment: Embodiment
    ) -> None:
        self.segmenter, self.pose_estimator = segmenter, pose_estimator
        self.planner, self.embodiment = planner, embodiment

    def privileged_reasons(self) -> frozenset[str]:
        """It scores its episodes and labels their failures; the upper-bound settings read more."""
        reasons = {SCORING, FAILURE_LABEL}
        if self.config.execution.planning_scene == "privileged":
            reasons.add(PLANNING_SCENE)
        if getattr(self.config, "labels", "estimated") == "privileged":
            reasons.add(LABELS)
        return frozenset(reasons)

    def executor(self, simulator: Simulator) -> Executor:
        """The executor for this simulator (kept between episodes), ready to plan."""
        if self._executor is None or self._executor.sim is not simulator:
            self._executor = Executor(simulator, self.planner, self.embodiment, self.config.execution)
        self._executor.prepare()
        return self._executor
