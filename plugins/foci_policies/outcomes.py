"""What a policy's moves come back as: a step's outcome, the pose check that can blame a
failure on perception, and a closed-loop correction of the waypoints still to come."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from foci_core.geometry.se3 import Pose
from foci_core.geometry.symmetry import pose_error
from foci_core.parts.privileged import SCORING, privileged
from foci_core.types import EpisodeFailure, JointTrajectory, Observation, PlanningScene

from .config import ExecutionSettings


@dataclass
class StepOutcome:
    ok: bool
    failure: EpisodeFailure | None = None
    reason: str = ""
    plan_seconds: float = 0.0
    moved: bool = False  # whether the arm moved before a failure (then no retry from the start)
    followed: int | None = None  # a track cut short (`partial`): how many of its waypoints were followed
    details: dict = field(default_factory=dict)  # what the compliant tracker met, for the record


class AirApproach(NamedTuple):
    """A held object's way to a segment's first waypoint by the air (`Executor._from_above`):
    the trajectories to execute before the descent, the descent (one waypoint; None: no way
    from above), the joints its plan ends at, and the planning seconds."""

    before: list[JointTrajectory]
    descent: Pose | None
    arrive: np.ndarray | None
    seconds: float

    @classmethod
    def none(cls, seconds: float = 0.0) -> AirApproach:
        return cls([], None, None, seconds)


@dataclass
class PoseCheck:
    """Estimated against true poses, kept so a failed episode can be blamed on perception."""

    errors: dict[str, tuple[float, float]] = field(default_factory=dict)  # name -> (m, deg)

    def add(self, name: str, estimate: Pose, observation: Observation, symmetry: str | None) -> None:
        with privileged(SCORING):  # the true pose only grades the estimate
            truth = observation.object_poses[name]
        t, r = pose_error(estimate, truth, symmetry)
        self.errors[name] = (float(t), float(np.degrees(r)))

    def worst_offender(self, settings: ExecutionSettings) -> str | None:
        for name, (t, r) in self.errors.items():
            if t > settings.pose_error_translation or r > settings.pose_error_rotation_deg:
                return f"{name} off by {100 * t:.1f} cm / {r:.1f} deg"
        return None


@dataclass
class Correction:
    """What a closed-loop look found moved, as a change of the canonical TCP waypoints still to
    come: `tcp' = left @ tcp @ right` (`left`: the target's move, in the world; `right`: the held
    object's new grasp offset, old^-1 @ new), and the planning scene at the new beliefs."""

    left: Pose
    right: Pose
    scene: PlanningScene | None = None

    def apply(self, canonical_tcp: Pose) -> Pose:
        return self.left @ canonical_tcp @ self.right
