"""Obstacles for the planner from what the camera sees: the table plane and columns of clutter.

The scene cloud (every point not on the robot or a task object) is cut into

- the table: the dominant plane facing up, fitted by RANSAC, becomes a slab whose top is that
  plane, spanning what the camera saw of it; a table moved up or down is found where it is;
- clutter: the points above the table, binned on a grid over the plane; each occupied cell is a
  column from the table to its highest point (one view cannot see behind or under an object, and
  what stands on a table fills the space below its top), and runs of neighbouring cells of about
  the same height merge into one box, so a scene is tens of boxes, not thousands.

Task objects are not here: they enter the planning scene through their own estimated poses and
meshes. Everything is in the world frame; "up" is world +z (gravity, as the robot knows it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from foci_core.geometry.se3 import Pose
from foci_core.types import CollisionObject


class ObservedSceneConfig(BaseModel):
    """How obstacles are read off the scene cloud (`foci_core.perception.obstacles`)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    cell: float = Field(0.02, gt=0, description="grid cell of the clutter columns (m)")
    min_height: float = Field(0.01, ge=0, description="points closer to the table than this are the table (m)")
    noise_sigmas: float = Field(4.0, ge=0, description="... or closer than this many std of the plane's residual")
    min_cell_points: int = Field(3, ge=1, description="fewer points in a cell are speckle, not an object")
    merge_tolerance: float = Field(0.01, ge=0, description="neighbouring columns this close in height merge (m)")
    reach: float = Field(1.2, gt=0, description="points farther than this from the robot base are ignored (m)")
    max_height: float = Field(1.0, gt=0, description="points higher than this above the table are ignored (m)")
    table_thickness: float = Field(0.05, gt=0, description="thickness of the table's slab (m)")
    plane_iterations: int = Field(200, ge=10, description="RANSAC iterations of the table fit")
    plane_tolerance: float = Field(0.004, gt=0, description="RANSAC inlier distance (m)")
    max_tilt_deg: float = Field(20.0, gt=0, le=90, description="the table's normal within this of world up")


TABLE = "table"
CLUTTER_PREFIX = "observed_"


@dataclass
class TablePlane:
    normal: np.ndarray  # (3,) unit, pointing up
    offset: float  # plane: normal . x = offset
    inliers: np.ndarray  # (N,) bool over the points it was fitted on
    residual_std: float

    def height(self, points: np.ndarray) -> np.ndarray:
        """Signed distance of each point above the plane."""
        return points @ self.normal - self.offset


def fit_table_plane(
    points: np.ndarray, settings: ObservedSceneConfig = ObservedSceneConfig(), seed: int = 0
) -> TablePlane | None:
    """The largest near-horizontal plane among `points` (RANSAC, then a least-squares refit on
    its inliers); None when there is no such plane."""
    points = np.asarray(points, dtype=np.float64)
    if len(points) < 50:
        return None
    rng = np.random.default_rng(seed)
    min_up = np.cos(np.radians(settings.max_tilt_deg))
    sample = points if len(points) <= 20000 else points[rng.choice(len(points), 20000, replace=False)]
    best, best_count = None, 0
    for _ in range(settings.plane_iterations):
        a, b, c = sample[rng.choice(len(sample), 3, replace=False)]
        n = np.cross(b - a, c - a)
        norm = np.linalg.norm(n)
        if norm < 1e-9:
            continue
        n = n / norm
        if n[2] < 0:
            n = -n
        if n[2] < min_up:
            continue
        count = int(np.count_nonzero(np.abs(sample @ n - n @ a) < settings.plane_tolerance))
        if count > best_count:
            best, best_count = (n, float(n @ a)), count
    if best is None:
        return None
    n, d = best
    inliers = np.abs(points @ n - d) < settings.plane_tolerance
    # least-squares refit: the normal is the smallest principal axis of the inliers
    p = points[inliers]
    centre = p.mean(axis=0)
    _, _, vt = np.linalg.svd(p - centre, full_matrices=False)
    n = vt[-1] if vt[-1][2] >= 0 else -vt[-1]
    d = float(n @ centre)
    residual = p @ n - d
    inliers = np.abs(points @ n - d) < max(settings.plane_tolerance, 3 * residual.std())
    return TablePlane(n, d, inliers, float(residual.std()))


def _plane_frame(plane: TablePlane) -> np.ndarray:
    """Rotation whose z is the plane's normal and whose x is world x projected on the plane."""
    z = plane.normal
    x = np.array([1.0, 0.0, 0.0]) - z[0] * z
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


def observed_obstacles(
    scene_cloud: np.ndarray | None, robot_base: Pose, settings: ObservedSceneConfig = ObservedSceneConfig()
) -> list[CollisionObject]:
    """The table slab and the clutter boxes seen in `scene_cloud` (world frame)."""
    if scene_cloud is None or len(scene_cloud) == 0:
        return []
    points = np.asarray(scene_cloud, dtype=np.float64)
    base = robot_base.translation
    points = points[np.linalg.norm(points[:, :2] - base[:2], axis=1) <= settings.reach]
    plane = fit_table_plane(points, settings)
    if plane is None:
        return _columns(points, None, settings)
    rot = _plane_frame(plane)
    local = (points - plane.normal * plane.offset) @ rot  # plane coordinates: z = height
    on_table = local[plane.inliers]
    lo, hi = on_table[:, :2].min(axis=0), on_table[:, :2].max(axis=0)
    centre = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, -settings.table_thickness / 2])
    half = np.array([(hi[0] - lo[0]) / 2, (hi[1] - lo[1]) / 2, settings.table_thickness / 2])
    table_pose = Pose.from_rt(rot, plane.normal * plane.offset + rot @ centre)
    table = CollisionObject(TABLE, table_pose, box_half_extents=half)
    return [table, *_columns(points, plane, settings)]


def _columns(points: np.ndarray, plane: TablePlane | None, settings: ObservedSceneConfig) -> list[CollisionObject]:
    if plane is None:  # no table seen: columns stand on the lowest point seen
        rot, origin = np.eye(3), np.array([0.0, 0.0, points[:, 2].min() if len(points) else 0.0])
        threshold = settings.min_height
    else:
        rot, origin = _plane_frame(plane), plane.normal * plane.offset
        threshold = max(settings.min_height, settings.noise_sigmas * plane.residual_std)
    local = (points - origin) @ rot
    keep = (local[:, 2] > threshold) & (local[:, 2] < settings.max_height)
    local = local[keep]
    if len(local) == 0:
        return []
    cells = np.floor(local[:, :2] / settings.cell).astype(np.int64)
    keys, inverse, counts = np.unique(cells, axis=0, return_inverse=True, return_counts=True)
    tops = np.zeros(len(keys))
    np.maximum.at(tops, inverse.reshape(-1), local[:, 2])
    solid = counts >= settings.min_cell_points
    keys, tops = keys[solid], tops[solid]
    boxes: list[CollisionObject] = []
    # runs along the grid's x of adjacent cells with about the same top merge into one box
    order = np.lexsort((keys[:, 0], keys[:, 1]))
    keys, tops = keys[order], tops[order]
    start = 0
    for i in range(1, len(keys) + 1):
        run_ends = (
            i == len(keys)
            or keys[i, 1] != keys[i - 1, 1]
            or keys[i, 0] != keys[i - 1, 0] + 1
            or abs(tops[i] - tops[start:i].min()) > settings.merge_tolerance
            or abs(tops[i] - tops[start:i].max()) > settings.merge_tolerance
        )
        if not run_ends:
            continue
        x0, x1 = keys[start, 0] * settings.cell, (keys[i - 1, 0] + 1) * settings.cell
        y0, y1 = keys[start, 1] * settings.cell, (keys[start, 1] + 1) * settings.cell
        top = float(tops[start:i].max())
        centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2, top / 2])
        half = np.array([(x1 - x0) / 2, (y1 - y0) / 2, top / 2])
        boxes.append(
            CollisionObject(
                f"{CLUTTER_PREFIX}{len(boxes)}", Pose.from_rt(rot, origin + rot @ centre), box_half_extents=half
            )
        )
        start = i
    return boxes
