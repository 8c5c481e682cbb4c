"""The table: the largest near-horizontal plane of what is left once the robot is out, fitted by
seeded RANSAC (all hypotheses scored in one batch, then a least-squares refit on the inliers), so
a table moved up or down is found where it is. Points on it or below it (the floor, the table's
edge) are scene; what stands on it is where the objects are."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from foci_core.perception.obstacles import TablePlane

_SAMPLE = 4000  # points the hypotheses are scored on: a plane is pinned down by far fewer


@dataclass
class TableSplit:
    plane: TablePlane | None
    height: np.ndarray  # (N,) signed height above the plane (z above the lowest point without one)
    above: np.ndarray  # (N,) bool: standing on the table, inside the workspace


def fit_plane(
    points: np.ndarray, tolerance: float, iterations: int = 200, max_tilt_deg: float = 20.0, seed: int = 0
) -> TablePlane | None:
    """The near-horizontal plane (normal within `max_tilt_deg` of world up) with the most points
    within `tolerance`; None when there is none."""
    if len(points) < 50:
        return None
    rng = np.random.default_rng(seed)
    sample = points[:: max(1, len(points) // _SAMPLE)]
    triples = sample[rng.integers(len(sample), size=(iterations, 3))]
    normals = np.cross(triples[:, 1] - triples[:, 0], triples[:, 2] - triples[:, 0])
    norm = np.linalg.norm(normals, axis=1)
    ok = norm > 1e-9
    normals = normals[ok] / norm[ok, None]
    normals *= np.where(normals[:, 2] < 0, -1.0, 1.0)[:, None]
    offsets = np.einsum("ij,ij->i", normals, triples[ok, 0])
    level = normals[:, 2] >= np.cos(np.radians(max_tilt_deg))
    if not level.any():
        return None
    normals, offsets = normals[level], offsets[level]
    counts = np.sum(np.abs(sample @ normals.T - offsets) < tolerance, axis=0)
    best = int(np.argmax(counts))
    inliers = np.abs(points @ normals[best] - offsets[best]) < tolerance
    p = points[inliers]
    centre = p.mean(axis=0)
    _, _, vt = np.linalg.svd(p[:: max(1, len(p) // 20000)] - centre, full_matrices=False)
    n = vt[-1] if vt[-1][2] >= 0 else -vt[-1]
    d = float(n @ centre)
    residual = p @ n - d
    return TablePlane(n, d, np.abs(points @ n - d) < max(tolerance, 3 * residual.std()), float(residual.std()))


def split_table(
    points: np.ndarray,
    band: float,
    workspace_reach: float,
    base_xy: np.ndarray,
    max_height: float,
    plane_tolerance: float,
    seed: int = 0,
) -> TableSplit:
    """The table plane of `points` and which points stand above it by more than `band` (or three
    times the plane's residual), within `workspace_reach` of the robot base in xy and below
    `max_height` over the table."""
    near = np.linalg.norm(points[:, :2] - base_xy, axis=1) <= workspace_reach
    plane = fit_plane(points[near], plane_tolerance, seed=seed)
    if plane is None:
        height = points[:, 2] - (points[near, 2].min() if near.any() else 0.0)
        threshold = band
    else:
        height = plane.height(points)
        threshold = max(band, 3.0 * plane.residual_std)
    return TableSplit(plane, height, near & (height > threshold) & (height < max_height))
