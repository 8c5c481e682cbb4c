"""Point-cloud primitives shared by registration and canonicalisation: voxel averaging, farthest-
point and random resampling, and area-weighted sampling of a mesh surface. Pure numpy, and
deterministic given a numpy Generator."""

from __future__ import annotations

import numpy as np

from foci_core.types import Mesh


def voxel_downsample(points: np.ndarray, voxel_size: float, normals: np.ndarray | None = None):
    """One point per occupied voxel: the mean of the points inside it (and their mean normal,
    renormalised, when `normals` is given). With normals, points facing different ways (by the
    normal's dominant signed axis) are kept apart, so the two faces of a plate thinner than a
    voxel do not melt into one layer with no normal. Order follows the sorted keys, so the result
    does not depend on the order of the input points."""
    points = np.asarray(points, dtype=np.float64)
    if voxel_size <= 0:
        raise ValueError(f"voxel_size must be positive, got {voxel_size}")
    if len(points) == 0:
        return (points.reshape(0, 3), None if normals is None else np.zeros((0, 3)))
    keys = np.floor(points / voxel_size).astype(np.int64)
    if normals is not None:
        n = np.asarray(normals, dtype=np.float64)
        dominant = np.argmax(np.abs(n), axis=1)
        facing = 2 * dominant + (n[np.arange(len(n)), dominant] > 0)
        keys = np.concatenate([keys, facing[:, None]], axis=1)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    sums = np.zeros((len(counts), 3))
    np.add.at(sums, inverse, points)
    out = sums / counts[:, None]
    if normals is None:
        return out, None
    nsum = np.zeros((len(counts), 3))
    np.add.at(nsum, inverse, np.asarray(normals, dtype=np.float64))
    norm = np.linalg.norm(nsum, axis=1, keepdims=True)
    return out, nsum / np.maximum(norm, 1e-12)


def farthest_point_indices(points: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of `count` points chosen greedily, each the farthest from those already chosen;
    the first is drawn with `rng`. Needs count <= len(points)."""
    n = len(points)
    if count > n:
        raise ValueError(f"cannot pick {count} farthest points among {n}")
    chosen = np.empty(count, dtype=np.int64)
    chosen[0] = rng.integers(n)
    dist = np.sum((points - points[chosen[0]]) ** 2, axis=1)
    for i in range(1, count):
        chosen[i] = int(np.argmax(dist))
        dist = np.minimum(dist, np.sum((points - points[chosen[i]]) ** 2, axis=1))
    return chosen


def resample(points: np.ndarray, count: int, method: str, rng: np.random.Generator) -> np.ndarray:
    """Exactly `count` points: farthest-point ("fps") or uniform ("random") subsampling when there
    are more; when there are fewer, all of them plus random repeats (repeats add no geometry)."""
    n = len(points)
    if n == 0:
        raise ValueError("cannot resample an empty cloud")
    if n <= count:
        extra = rng.integers(n, size=count - n)
        return np.concatenate([points, points[extra]])
    if method == "fps":
        return points[farthest_point_indices(points, count, rng)]
    if method == "random":
        return points[np.sort(rng.choice(n, size=count, replace=False))]
    raise ValueError(f"sampling must be 'fps' or 'random', got {method!r}")


def face_normals(mesh: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """(unit normals, areas) of the mesh's triangles. A closed mesh wound inwards is flipped, so
    that normals point out of the object whichever way its author wound it."""
    v = np.asarray(mesh.vertices, dtype=np.float64)[np.asarray(mesh.faces, dtype=np.int64)]
    cross = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    double_area = np.linalg.norm(cross, axis=1)
    normals = cross / np.maximum(double_area, 1e-18)[:, None]
    # Signed volume of the (closed) surface; negative means the faces are wound inwards.
    signed_volume = np.einsum("ij,ij->", v[:, 0], np.cross(v[:, 1], v[:, 2])) / 6.0
    if signed_volume < 0:
        normals = -normals
    return normals, 0.5 * double_area


def sample_surface(mesh: Mesh, count: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """`count` points spread uniformly over the mesh's area, with their faces' outward normals."""
    normals, areas = face_normals(mesh)
    if areas.sum() <= 0:
        raise ValueError("the mesh has no area")
    faces = rng.choice(len(areas), size=count, p=areas / areas.sum())
    tri = np.asarray(mesh.vertices, dtype=np.float64)[np.asarray(mesh.faces)[faces]]
    u, v = rng.random(count), rng.random(count)
    flip = u + v > 1  # fold the unit square onto the triangle
    u, v = np.where(flip, 1 - u, u), np.where(flip, 1 - v, v)
    points = tri[:, 0] + u[:, None] * (tri[:, 1] - tri[:, 0]) + v[:, None] * (tri[:, 2] - tri[:, 0])
    return points, normals[faces]
