"""Training data from `TrainingSample` lists: validation, fixed-size clouds, augmentation, batches.

A sample's clouds may have any number of points; each batch draws `num_points` of them (without
replacement where there are enough), so every epoch sees a different subset. Augmentation
(training only) drops a random share of the points, jitters each cloud by a small rigid motion
(the label stays: it imitates canonicalisation error of the pose estimate) and adds point noise.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from foci_core.errors import FociError
from foci_core.geometry.se3 import Pose, axis_angle_to_matrix, resample_poses
from foci_core.types import InteractionKind, TrainingSample

from .config import AugmentationConfig

MIN_POS_SCALE = 0.02  # metres; one demo gives near-identical labels, whose spread is no scale


def _check_cloud(cloud, what: str, index: int) -> np.ndarray:
    arr = np.asarray(cloud, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3 or len(arr) == 0:
        raise FociError(f"training sample {index}: {what} must be a non-empty (N, 3) array, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise FociError(f"training sample {index}: {what} has NaN or infinite points")
    return arr


def sample_points(cloud: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    """`count` points of `cloud`: a random subset, or all of them plus random repeats."""
    n = len(cloud)
    if n >= count:
        idx = rng.choice(n, size=count, replace=False)
    else:
        idx = np.concatenate([np.arange(n), rng.choice(n, size=count - n, replace=True)])
    return cloud[idx]


def augment_cloud(cloud: np.ndarray, count: int, aug: AugmentationConfig, rng: np.random.Generator) -> np.ndarray:
    keep_share = 1.0 - rng.uniform(0.0, aug.point_dropout)
    kept = cloud[rng.random(len(cloud)) < keep_share] if len(cloud) > 1 else cloud
    if len(kept) == 0:
        kept = cloud
    pts = sample_points(kept, count, rng)
    if aug.jitter_rotation_deg > 0 or aug.jitter_translation > 0:
        axis = rng.normal(size=3)
        axis /= max(np.linalg.norm(axis), 1e-12)
        angle = np.deg2rad(rng.uniform(-aug.jitter_rotation_deg, aug.jitter_rotation_deg))
        rot = axis_angle_to_matrix(axis * angle)
        shift = rng.uniform(-aug.jitter_translation, aug.jitter_translation, size=3)
        pts = pts @ rot.T + shift
    if aug.point_noise > 0:
        pts = pts + rng.normal(scale=aug.point_noise, size=pts.shape)
    return pts


@dataclass
class Batch:
    source: np.ndarray  # (B, N, 3) float32
    target: np.ndarray
    text: np.ndarray  # (B, T)
    poses: np.ndarray  # (B, n, 9)
    source_pose: np.ndarray | None  # (B, 9)


class InteractionDataset:
    """Validated samples of one interaction kind, with their labels as (n, 9) vectors."""

    def __init__(
        self,
        samples: Sequence[TrainingSample],
        horizon: int,
        text_embeddings: dict[str, np.ndarray],
        need_source_pose: bool = False,
    ):
        if not samples:
            raise FociError("no training samples: the dataset is empty")
        kinds = {InteractionKind(s.kind) for s in samples}
        if len(kinds) > 1:
            raise FociError(
                "training samples mix GOI and OOI; train one model per kind "
                "(foci_policies.model.training.train_interactions splits them)"
            )
        self.kind = kinds.pop()
        self.samples = list(samples)
        self.horizon = horizon
        self.sources, self.targets, poses, src_poses = [], [], [], []
        for i, s in enumerate(self.samples):
            self.sources.append(_check_cloud(s.source_cloud, "source_cloud", i))
            self.targets.append(_check_cloud(s.target_cloud, "target_cloud", i))
            traj = s.rel_traj
            if not isinstance(traj, Pose) or len(traj.shape) != 1 or len(traj) == 0:
                raise FociError(f"training sample {i}: rel_traj must be a 1-D Pose sequence")
            if len(traj) != horizon:
                traj = resample_poses(traj, horizon)
            poses.append(traj.vector9())
            if need_source_pose:
                if s.source_in_target is None:
                    raise FociError(f"training sample {i}: pose_features is on but source_in_target is missing")
                src_poses.append(s.source_in_target.vector9().reshape(9))
            if s.instruction not in text_embeddings:
                raise FociError(f"training sample {i}: no text embedding for instruction {s.instruction!r}")
        self.poses = np.stack(poses).astype(np.float32)
        self.source_poses = np.stack(src_poses).astype(np.float32) if need_source_pose else None
        self.text = np.stack([text_embeddings[s.instruction] for s in self.samples]).astype(np.float32)

    def __len__(self) -> int:
        return len(self.samples)

    def statistics(self) -> dict[str, float | list[float]]:
        """Normalisation of the model: cloud scale, and mean / spread of the label translations."""
        radii = [np.linalg.norm(c, axis=1).max() for c in (*self.sources, *self.targets)]
        cloud_scale = max(float(np.mean(radii)), 1e-3)
        t = self.poses[..., :3].reshape(-1, 3).astype(np.float64)
        pos_mean = t.mean(axis=0)
        pos_scale = max(float(np.sqrt(((t - pos_mean) ** 2).sum(-1).mean())), MIN_POS_SCALE)
        return {"cloud_scale": cloud_scale, "pos_mean": pos_mean.tolist(), "pos_scale": pos_scale}

    def batch(
        self, indices: Sequence[int], num_points: int, rng: np.random.Generator, aug: AugmentationConfig | None
    ) -> Batch:
        def clouds(which):
            if aug is None:
                return np.stack([sample_points(which[i], num_points, rng) for i in indices])
            return np.stack([augment_cloud(which[i], num_points, aug, rng) for i in indices])

        idx = np.asarray(indices)
        return Batch(
            clouds(self.sources).astype(np.float32),
            clouds(self.targets).astype(np.float32),
            self.text[idx],
            self.poses[idx],
            None if self.source_poses is None else self.source_poses[idx],
        )
