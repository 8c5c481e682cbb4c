"""Clusters of the points above the table: connected components of the occupied cells of a voxel
grid (26-neighbourhood), so two points belong together when a chain of occupied cells joins
them. At the default camera's resolution grazing faces are sampled 7-12 mm apart, so the cell is
about a centimetre: smaller cells split one object into several."""

from __future__ import annotations

import numpy as np


def voxel_clusters(points: np.ndarray, cell: float, min_points: int) -> list[np.ndarray]:
    """Index arrays into `points`, one per cluster of at least `min_points` points, largest first
    (ties by lowest index: deterministic)."""
    from scipy import ndimage

    if len(points) == 0:
        return []
    keys = np.floor(points / cell).astype(np.int64)
    keys -= keys.min(axis=0)
    shape = keys.max(axis=0) + 1
    if int(np.prod(shape)) > 50_000_000:  # a stray far point: fall back to sparse neighbours
        return _sparse_clusters(points, cell, min_points)
    grid = np.zeros(shape, dtype=bool)
    grid[keys[:, 0], keys[:, 1], keys[:, 2]] = True
    labels, _ = ndimage.label(grid, structure=np.ones((3, 3, 3), dtype=bool))
    point_labels = labels[keys[:, 0], keys[:, 1], keys[:, 2]]
    return _groups(point_labels, min_points)


def _sparse_clusters(points: np.ndarray, cell: float, min_points: int) -> list[np.ndarray]:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    pairs = cKDTree(points).query_pairs(cell * np.sqrt(3), output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(points),) * 2)
    _, labels = connected_components(graph, directed=False)
    return _groups(labels, min_points)


def _groups(labels: np.ndarray, min_points: int) -> list[np.ndarray]:
    order = np.argsort(labels, kind="stable")
    _, starts, counts = np.unique(labels[order], return_index=True, return_counts=True)
    groups = [order[s : s + c] for s, c in zip(starts, counts) if c >= min_points]
    groups.sort(key=lambda g: (-len(g), int(g[0])))
    return groups
