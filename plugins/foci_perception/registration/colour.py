"""Colour: a peg is geometrically a square prism, only its colours tell head from tail.

Observed and model colours are compared as chromaticities in linear light (shading scales the
three channels alike), each classified to the nearest of the mesh's distinct colours (its
palette); a registration score then counts how many observed inliers agree with the model's class.
"""

from __future__ import annotations

import numpy as np

from foci_core.types import Mesh

from .levels import require_open3d

_DARK = 0.02  # linear-light R+G+B below which a pixel's chromaticity is mostly noise
_SAME_HUE = 0.06  # chromaticity distance within which two model colours count as one
_MATCH = 0.15  # farthest an observed chromaticity may lie from its palette colour


def chromaticity(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """((N, 2) r, g chromaticity in linear light, (N,) bool bright enough) of uint8 sRGB colours.
    Shading scales all three linear channels alike, so r/(r+g+b), g/(r+g+b) stay put where
    plain RGB distances would not."""
    c = np.asarray(rgb, dtype=np.float64).reshape(-1, 3) / 255.0
    linear = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    total = linear.sum(axis=1)
    return linear[:, :2] / np.maximum(total, 1e-9)[:, None], total > _DARK


def color_palette(vertex_colors: np.ndarray | None) -> np.ndarray | None:
    """Distinct chromaticities among a mesh's vertex colours (greedy merge within _SAME_HUE);
    None unless there are at least two, since one colour cannot tell poses apart."""
    if vertex_colors is None or len(vertex_colors) == 0:
        return None
    chroma, _ = chromaticity(np.unique(np.asarray(vertex_colors, np.uint8).reshape(-1, 3), axis=0))
    palette: list[np.ndarray] = []
    for c in chroma:
        if all(np.linalg.norm(c - p) > _SAME_HUE for p in palette):
            palette.append(c)
    return np.array(palette) if len(palette) >= 2 else None


def classify_colors(rgb: np.ndarray, palette: np.ndarray) -> np.ndarray:
    """(N,) index of the nearest palette chromaticity per colour; -1 where too dark or too far
    from every palette colour (a highlight, a shadow): such points do not vote."""
    chroma, bright = chromaticity(rgb)
    distance = np.linalg.norm(chroma[:, None] - palette[None], axis=2)
    labels = np.argmin(distance, axis=1)
    return np.where(bright & (distance[np.arange(len(labels)), labels] < _MATCH), labels, -1)


def surface_labels(raycaster, mesh: Mesh, palette: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Palette index of each model-frame point: the colour with the largest summed barycentric
    weight over the vertices of the nearest face. (The nearest vertex alone would be wrong on a
    long face spanning two colours: a prism's side face, whose corners are half head, half tail.)"""
    o3d = require_open3d()
    hit = raycaster.compute_closest_points(o3d.core.Tensor(np.asarray(points, dtype=np.float32)))
    faces = np.asarray(mesh.faces, dtype=np.int64)[hit["primitive_ids"].numpy().astype(np.int64)]
    uv = hit["primitive_uvs"].numpy().astype(np.float64)
    weights = np.stack([1.0 - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]], axis=1)
    vertex_labels = classify_colors(mesh.vertex_colors, palette)[faces]  # (M, 3)
    votes = np.zeros((len(points), len(palette)))
    for corner in range(3):
        known = vertex_labels[:, corner] >= 0
        np.add.at(votes, (np.nonzero(known)[0], vertex_labels[known, corner]), weights[known, corner])
    return np.where(votes.max(axis=1) > 0, np.argmax(votes, axis=1), -1)
