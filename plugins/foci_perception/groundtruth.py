"""The simulator's privileged object poses: the paper's "w/ GT Pose" upper bound."""

from __future__ import annotations

from foci_core.errors import FociError
from foci_core.parts.interfaces import PoseEstimator
from foci_core.parts.privileged import GT_POSE, privileged
from foci_core.types import GRIPPER, Mesh, Observation, PoseEstimate

from .config import GroundTruthConfig


class GroundTruthEstimator(PoseEstimator):
    """Privileged simulator poses (Observation.object_poses), confidence 1."""

    config_class = GroundTruthConfig

    def privileged_reasons(self) -> frozenset[str]:
        return frozenset({GT_POSE})

    def estimate(self, observation: Observation, name: str, mesh: Mesh | None = None) -> PoseEstimate:
        if name == GRIPPER:
            return PoseEstimate(observation.tcp_pose.copy(), 1.0, {"estimator": "gt", "source": "tcp"})
        try:
            with privileged(GT_POSE):  # this estimator is the named upper bound
                pose = observation.object_poses[name]
        except KeyError:
            with privileged(GT_POSE):
                known = ", ".join(sorted(observation.object_poses)) or "none"
            raise FociError(f"pose estimator 'gt': the observation has no pose of '{name}'; objects: {known}") from None
        return PoseEstimate(pose.copy(), 1.0, {"estimator": "gt"})
