"""What the built-in policies share: the recipe's parts they perceive, segment and move with."""

from __future__ import annotations

from pathlib import Path
from typing import ClassVar

import numpy as np

from foci_core.errors import DataFileError
from foci_core.parts.interfaces import Embodiment, MotionPlanner, Policy, PoseEstimator, Segmenter, Simulator
from foci_core.parts.privileged import FAILURE_LABEL, LABELS, PLANNING_SCENE, SCORING
from foci_core.types import Demo, InteractionSegment, TaskSpec

from .execution import Executor
from .samples import training_demos

Segments = dict[int, list[InteractionSegment]]  # demo seed -> one segment per subtask


class PlanningPolicy(Policy):
    """A policy that estimates poses with the recipe's estimator, cuts its demos with the
    recipe's segmenter and moves the arm with the recipe's planner and embodiment."""

    uses = ("segmenter", "pose_estimator", "planner", "embodiment")
    # the file that makes a folder this policy's checkpoint, and what the policy is called in
    # the line refusing a folder without it
    checkpoint_file: ClassVar[str] = ""
    checkpoint_kind: ClassVar[str] = ""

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

    def is_checkpoint(self, folder: Path) -> bool:
        return (Path(folder) / self.checkpoint_file).is_file()

    def _checkpoint_path(self, checkpoint: Path) -> Path:
        """The checkpoint's own file, or a DataFileError naming the folder that lacks it."""
        path = Path(checkpoint) / self.checkpoint_file
        if not path.is_file():
            raise DataFileError(f"{checkpoint}: not a {self.checkpoint_kind} checkpoint (no {self.checkpoint_file})")
        return path

    def learning_view(self, demos: list[Demo], task: TaskSpec) -> list[Demo]:
        """The demos as this policy learns from them: each object's track as its pose estimator
        sees it (`labels: estimated`), or as recorded (`privileged`, an upper bound)."""
        return training_demos(demos, task, self.pose_estimator, self.config.labels)

    @staticmethod
    def seen_rotations(view: list[Demo], task: TaskSpec) -> dict[str, list[list[list[float]]]]:
        """Each task object's rotation (3x3) where each of `view`'s demos found it at its start:
        what tells poses apart that a picture no longer does (`nearest_to_seen`)."""
        return {
            name: [np.asarray(d.object_poses[name][0].rotation, float).tolist() for d in view]
            for name in task.objects
            if name not in task.markers and all(name in d.object_poses for d in view)
        }

    def segment(self, demos: list[Demo], task: TaskSpec) -> Segments:
        """The recipe's segmenter on the demos as this policy learns from them."""
        return {int(d.seed): self.segmenter.segment(d, task) for d in self.learning_view(demos, task)}

    def segments_of(
        self, demos: list[Demo], task: TaskSpec, segments: Segments | None
    ) -> list[list[InteractionSegment]]:
        """Each of `demos`' segments (`demos` as `learning_view` gives them): those given (the
        segments stage's record), else the segmenter's now."""
        if segments is None:
            return [self.segmenter.segment(d, task) for d in demos]
        missing = [d.seed for d in demos if int(d.seed) not in segments]
        if missing:
            raise DataFileError(
                f"the segments record of task '{task.name}' has no segments for demo seed {missing[0]}; "
                "make it again (the 'segments' stage with --fresh)"
            )
        return [segments[int(d.seed)] for d in demos]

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
