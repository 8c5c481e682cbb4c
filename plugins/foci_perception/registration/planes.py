"""Planar patches: the large faces of a model's outer surface and the dominant planes of an
observed cloud, which the plane hypotheses lay onto each other."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .levels import Level


@dataclass
class Plane:
    """A planar patch: outward (model) or camera-facing (scene) normal, the centre of its extent,
    its principal in-plane axis and its extents along that axis and the one across."""

    normal: np.ndarray
    centre: np.ndarray
    axis: np.ndarray
    extent: np.ndarray  # (2,) along `axis`, along normal x axis
    points: int


def patch(points: np.ndarray, normal: np.ndarray, trim: float = 0.0) -> Plane:
    """The Plane of coplanar `points` with this normal (principal axis by PCA); the extent
    leaves out the `trim` share of points at each end (stray points of an observed cloud)."""
    centroid = points.mean(axis=0)
    flat = points - centroid
    flat -= np.outer(flat @ normal, normal)
    _, _, vt = np.linalg.svd(flat, full_matrices=False)
    axis = vt[0] - normal * (vt[0] @ normal)
    axis /= np.linalg.norm(axis)
    frame = np.stack([axis, np.cross(normal, axis)])
    uv = flat @ frame.T
    lo, hi = np.percentile(uv, 100 * trim, axis=0), np.percentile(uv, 100 * (1 - trim), axis=0)
    return Plane(normal, centroid + 0.5 * (lo + hi) @ frame, axis, hi - lo, len(points))


def model_faces(
    points: np.ndarray, normals: np.ndarray, voxel: float, count: int = 6, min_share: float = 0.03
) -> list[Plane]:
    """The `count` largest planar faces among outer-surface samples (whose normals are their
    triangles' normals): samples grouped by normal, then by offset along it."""
    keys = np.round(normals, 3)
    _, group = np.unique(keys, axis=0, return_inverse=True)
    group = group.reshape(-1)
    out = []
    for g in range(group.max() + 1):
        members = np.nonzero(group == g)[0]
        if len(members) < min_share * len(points):
            continue
        normal = normals[members[0]] / np.linalg.norm(normals[members[0]])
        offset = points[members] @ normal
        order = np.argsort(offset)
        breaks = np.nonzero(np.diff(offset[order]) > 0.5 * voxel)[0] + 1
        for run in np.split(order, breaks):
            if len(run) >= min_share * len(points):
                out.append(patch(points[members[run]], normal))
    out.sort(key=lambda f: -f.points)
    return out[:count]


def scene_planes(level: Level, count: int = 2, min_share: float = 0.2) -> list[Plane]:
    """Up to `count` dominant planes of an observed cloud (deterministic RANSAC seeded by every
    k-th point and its normal), each taking at least `min_share` of the points."""
    points, normals = level.points, level.normals
    left = np.arange(len(points))
    out = []
    for _ in range(count):
        if len(left) < max(10, min_share * len(points)):
            break
        seeds = left[:: max(1, len(left) // 100)]
        n = normals[seeds]
        dist = np.abs((points[left][None] - points[seeds][:, None]) @ n[..., None])[..., 0]
        agree = np.abs(normals[left] @ n.T).T > 0.9
        inlier = (dist < level.voxel) & agree
        best = int(np.argmax(inlier.sum(axis=1)))
        members = left[inlier[best]]
        if len(members) < min_share * len(points):
            break
        _, _, vt = np.linalg.svd(points[members] - points[members].mean(axis=0), full_matrices=False)
        normal = vt[2] if vt[2] @ normals[members].mean(axis=0) > 0 else -vt[2]
        out.append(patch(points[members], normal, trim=0.01))
        left = left[~inlier[best]]
    return out
