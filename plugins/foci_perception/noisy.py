"""Bounded uniform pose noise on top of any estimator: the paper's robustness study.

Each estimate is perturbed independently: a translation drawn uniformly in [-t, t] on each world
axis, and a rotation about the object's origin made of angles drawn uniformly in [-r, r] about
each world axis (applied x, then y, then z). The stream of draws is seeded per object name (and
per episode, from `begin_episode`), so the noise an object gets does not depend on the order in
which objects are estimated, nor on the episodes run before.
"""

from __future__ import annotations

import zlib

import numpy as np

from foci_core.geometry.se3 import Pose, axis_angle_to_matrix
from foci_core.parts.interfaces import PoseEstimator
from foci_core.types import GRIPPER, Mesh, Observation, PoseEstimate

from .config import NoisyConfig


def euler_xyz_matrix(angles: np.ndarray) -> np.ndarray:
    """Rotation by angles[0] about x, then angles[1] about y, then angles[2] about z (fixed axes)."""
    rx, ry, rz = (axis_angle_to_matrix(np.eye(3)[i] * angles[i]) for i in range(3))
    return rz @ ry @ rx


def perturb(pose: Pose, translation: float, rotation_rad: float, rng: np.random.Generator) -> tuple[Pose, np.ndarray]:
    """`pose` with bounded uniform noise; also returns the draws (dx, dy, dz, ax, ay, az)."""
    draws = np.concatenate([rng.uniform(-translation, translation, 3), rng.uniform(-rotation_rad, rotation_rad, 3)])
    rot = euler_xyz_matrix(draws[3:]) @ pose.rotation
    return Pose.from_rt(rot, pose.translation + draws[:3]), draws


class NoisyEstimator(PoseEstimator):
    """Another estimator's poses plus seeded, bounded, uniform per-axis noise."""

    config_class = NoisyConfig

    def __init__(self, config: NoisyConfig | None = None):
        super().__init__(config)
        from foci_core.plugins.registry import get_registry

        self.base = get_registry().build("pose_estimator", self.config.base, self.config.base_params)
        self._streams: dict[str, np.random.Generator] = {}
        self._episode: list[int] = []  # the episode's seed, once begin_episode named one

    def begin_episode(self, seed: int) -> None:
        """Each episode draws its own noise, whatever ran before it."""
        self._episode = [int(seed)]
        self._streams = {}
        self.base.begin_episode(seed)

    def privileged_reasons(self) -> frozenset[str]:
        return self.base.privileged_reasons()  # what its base estimator reads

    def _rng(self, name: str) -> np.random.Generator:
        if name not in self._streams:
            self._streams[name] = np.random.default_rng([self.config.seed, zlib.crc32(name.encode()), *self._episode])
        return self._streams[name]

    def estimate(self, observation: Observation, name: str, mesh: Mesh | None = None) -> PoseEstimate:
        inner = self.base.estimate(observation, name, mesh)
        if name == GRIPPER:  # the robot knows where its own hand is
            return inner
        pose, draws = perturb(
            inner.pose, self.config.translation, np.radians(self.config.rotation_deg), self._rng(name)
        )
        info = {
            **inner.info,
            "estimator": "noisy",
            "base": self.config.base,
            "noise_translation": draws[:3].tolist(),
            "noise_rotation_deg": np.degrees(draws[3:]).tolist(),
        }
        return PoseEstimate(pose, inner.confidence, info)
