"""Alignment steps: batched Kabsch fits, a grid for nearest-point look-ups, batched
point-to-plane ICP from many starts at once, and open3d's ICP for a single refinement."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from foci_core.geometry.se3 import axis_angle_to_matrix

from .levels import Level, require_open3d


def kabsch(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Batched least-squares rigid transforms (B, 4, 4) taking (B, k, 3) src onto dst."""
    cs, cd = src.mean(axis=1, keepdims=True), dst.mean(axis=1, keepdims=True)
    h = np.einsum("bki,bkj->bij", src - cs, dst - cd)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(np.einsum("bij,bjk->bik", vt.transpose(0, 2, 1), u.transpose(0, 2, 1))))
    fix = np.broadcast_to(np.eye(3), h.shape).copy()
    fix[:, 2, 2] = d
    rot = np.einsum("bji,bjk,blk->bil", vt, fix, u)
    out = np.broadcast_to(np.eye(4), (len(h), 4, 4)).copy()
    out[:, :3, :3] = rot
    out[:, :3, 3] = cd[:, 0] - np.einsum("bij,bj->bi", rot, cs[:, 0])
    return out


class NearestGrid:
    """Nearest-point look-up by a precomputed grid: each cell of a box around the points keeps the
    index of the point nearest its centre. Approximate (off by up to a cell) but a plain array
    gather, which is what the many-start coarse ICP needs."""

    def __init__(self, points: np.ndarray, margin: float, cell: float, max_cells: int = 32):
        lo, hi = points.min(axis=0) - margin, points.max(axis=0) + margin
        cell = max(cell, float(np.max(hi - lo)) / max_cells)
        self.origin, self.cell = lo, cell
        self.shape = np.ceil((hi - lo) / cell).astype(np.int64) + 1
        axes = [lo[i] + cell * (np.arange(self.shape[i]) + 0.5) for i in range(3)]
        centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        self.index = cKDTree(points).query(centres, k=1)[1].astype(np.int32)

    def query(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(index of the nearest stored point, True where `points` lie inside the grid)."""
        ijk = np.floor((points - self.origin) / self.cell).astype(np.int64)
        inside = np.all((ijk >= 0) & (ijk < self.shape), axis=-1)
        ijk = np.where(inside[..., None], ijk, 0)
        flat = (ijk[..., 0] * self.shape[1] + ijk[..., 1]) * self.shape[2] + ijk[..., 2]
        return self.index[flat], inside


def batched_point_to_plane(
    source: np.ndarray,
    target: Level,
    nearest,
    inits: np.ndarray,
    max_distance: float,
    iterations: int,
    source_normals: np.ndarray | None = None,
    oriented: bool = True,
    min_agreement: float = 0.5,
) -> np.ndarray:
    """Point-to-plane ICP of one source cloud from many starts at once: (K, 4, 4) transforms
    taking `source` (N, 3) onto `target` (points with normals). `nearest((K, N, 3) points)` gives
    (index of the nearest target point, found). Each iteration matches every moved point to its
    nearest target point within `max_distance` and solves the linearised 6-DoF least-squares
    step of each start. With `source_normals`, a match whose normals' cosine is below
    `min_agreement` (up to sign unless `oriented`) is dropped: the floor of a tray must not slide
    onto its bottom. Far starts need a low bar (-0.5: only opposite faces), near ones a high one."""
    transforms = np.array(inits, dtype=np.float64)
    k = len(transforms)
    for _ in range(iterations):
        # matmul rather than einsum: several times faster for these (K, N, 3) stacks
        rot_t = np.swapaxes(transforms[:, :3, :3], 1, 2)
        moved = source[None] @ rot_t + transforms[:, None, :3, 3]
        index, inside = nearest(moved)
        q, n = target.points[index], target.normals[index]
        valid = inside & (np.sum((moved - q) ** 2, axis=2) < max_distance**2)
        if source_normals is not None:
            agree = np.sum((source_normals[None] @ rot_t) * n, axis=2)
            valid &= (agree if oriented else np.abs(agree)) > min_agreement
        rows = np.concatenate([np.cross(moved, n), n], axis=2) * valid[..., None]
        residual = -np.sum((moved - q) * n, axis=2) * valid
        lhs = np.swapaxes(rows, 1, 2) @ rows + 1e-9 * np.eye(6)
        step = np.linalg.solve(lhs, np.swapaxes(rows, 1, 2) @ residual[..., None])[..., 0]
        update = np.broadcast_to(np.eye(4), (k, 4, 4)).copy()
        update[:, :3, :3] = axis_angle_to_matrix(step[:, :3])
        update[:, :3, 3] = step[:, 3:]
        transforms = np.where((valid.sum(axis=1) >= 6)[:, None, None], update @ transforms, transforms)
    return transforms


def open3d_icp(
    scene: Level, model: Level, init: np.ndarray, distance: float, iterations: int, generalized: bool = False
) -> np.ndarray:
    """open3d ICP of `scene` onto `model` from `init` (point-to-plane; Generalized ICP when
    `generalized`); the start is kept when ICP found nothing to pull on."""
    reg = require_open3d().pipelines.registration
    criteria = reg.ICPConvergenceCriteria(relative_fitness=1e-7, relative_rmse=1e-7, max_iteration=iterations)
    if generalized:
        result = reg.registration_generalized_icp(
            scene.cloud, model.cloud, distance, init, reg.TransformationEstimationForGeneralizedICP(), criteria
        )
    else:
        result = reg.registration_icp(
            scene.cloud, model.cloud, distance, init, reg.TransformationEstimationPointToPlane(), criteria
        )
    if len(result.correspondence_set) < 3:
        return init
    return np.asarray(result.transformation).copy()
