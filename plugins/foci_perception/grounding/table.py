"""The table: the largest near-horizontal plane of what is left once the robot is out, fitted by
seeded RANSAC (`foci_perception.obstacles.fit_table_plane`), so a table moved up or down is found
where it is. Points on it or below it (the floor, the table's edge) are scene; what stands on it
is where the objects are."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import ObservedSceneConfig
from ..obstacles import TablePlane, fit_table_plane


@dataclass
class TableSplit:
    plane: TablePlane | None
    height: np.ndarray  # (N,) signed height above the plane (z above the lowest point without one)
    above: np.ndarray  # (N,) bool: standing on the table, inside the workspace


def split_table(points: np.ndarray, band: float, workspace_reach: float, base_xy: np.ndarray,
                max_height: float, plane_tolerance: float, seed: int = 0) -> TableSplit:
    """The table plane of `points` and which points stand above it by more than `band` (or
    `noise_sigmas` of the plane's residual), within `workspace_reach` of the robot base in xy and
    below `max_height` over the table."""
    settings = ObservedSceneConfig(plane_tolerance=plane_tolerance)
    near = np.linalg.norm(points[:, :2] - base_xy, axis=1) <= workspace_reach
    candidates = points[near]
    # a few thousand points pin a plane down as well as all of them, at a fraction of the cost
    stride = max(1, len(candidates) // 4000)
    plane = fit_table_plane(candidates[::stride], settings, seed=seed)
    if plane is None:
        height = points[:, 2] - (points[near, 2].min() if near.any() else 0.0)
        threshold = band
    else:
        height = plane.height(points)
        threshold = max(band, 3.0 * plane.residual_std)
    return TableSplit(plane, height, near & (height > threshold) & (height < max_height))
