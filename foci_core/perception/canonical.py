"""Canonicalisation: an object's observed cloud expressed in its own (estimated) frame, voxelised
and resampled to a fixed number of points, as the model's encoders take it.

    from foci_core.perception.canonical import canonicalize
    points = canonicalize(obs.clouds["peg"], estimate.pose, rng=np.random.default_rng(seed))
    # (2048, 3) float32, in the peg's frame

Defaults follow the reference training set-up: 4 mm voxels, 2048 points, farthest-point sampling.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np

from foci_core.errors import FociError
from foci_core.geometry.se3 import Pose
from foci_core.types import Observation

from .pointcloud import resample, voxel_downsample

DEFAULT_VOXEL = 0.004
DEFAULT_POINTS = 2048
SAMPLING_METHODS = ("fps", "random")


def canonicalize(
    points: np.ndarray,
    object_pose: Pose,
    voxel_size: float = DEFAULT_VOXEL,
    num_points: int = DEFAULT_POINTS,
    sampling: str = "fps",
    rng: np.random.Generator | None = None,
    name: str = "object",
) -> np.ndarray:
    """(num_points, 3) float32: `points` (world frame, (N, 3)) moved into the frame of
    `object_pose` (the object's world pose), averaged per `voxel_size` voxel (0 or None: no
    voxelisation) and resampled to exactly `num_points` by `sampling` ("fps": farthest-point,
    "random": uniform without replacement). A cloud with fewer voxels than `num_points` keeps all
    of them and repeats random ones. `rng` drives every random choice (default: seed 0).

    Raises FociError for an empty cloud or an unknown sampling method; `name` goes in the message.
    """
    if sampling not in SAMPLING_METHODS:
        raise FociError(
            f"canonicalisation of '{name}': unknown sampling {sampling!r}; accepted: {', '.join(SAMPLING_METHODS)}"
        )
    if num_points < 1:
        raise FociError(f"canonicalisation of '{name}': num_points must be at least 1, got {num_points}")
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    points = points[np.all(np.isfinite(points), axis=1)]
    if len(points) == 0:
        raise FociError(f"canonicalisation of '{name}': the cloud is empty (object not seen)")
    if rng is None:
        rng = np.random.default_rng(0)
    local = object_pose.inv().apply(points)
    if voxel_size:
        local, _ = voxel_downsample(local, voxel_size)
    return resample(local, num_points, sampling, rng).astype(np.float32)


def canonicalize_observation(
    observation: Observation,
    poses: Mapping[str, Pose],
    names: Iterable[str] | None = None,
    voxel_size: float = DEFAULT_VOXEL,
    num_points: int = DEFAULT_POINTS,
    sampling: str = "fps",
    rng: np.random.Generator | None = None,
) -> dict[str, np.ndarray]:
    """`canonicalize` for several objects of one observation (default: every object in `poses`)."""
    rng = np.random.default_rng(0) if rng is None else rng
    out = {}
    for name in list(poses) if names is None else list(names):
        if name not in observation.clouds:
            raise FociError(
                f"canonicalisation: the observation at step {observation.step} has no cloud "
                f"of '{name}'; clouds: {', '.join(sorted(observation.clouds)) or 'none'}"
            )
        if name not in poses:
            raise FociError(f"canonicalisation: no pose given for '{name}'")
        out[name] = canonicalize(observation.clouds[name], poses[name], voxel_size, num_points, sampling, rng, name)
    return out
