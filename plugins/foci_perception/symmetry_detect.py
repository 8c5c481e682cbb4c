"""Which of the named symmetries a mesh has about its own frame, found by testing group elements
on surface samples. Covers the discrete, axis-aligned groups (objects built from boxes); a
continuous symmetry (sphere, cylinder) must be declared in the task."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from foci_core.geometry.symmetry import SYMMETRIES
from foci_core.perception.pointcloud import sample_surface
from foci_core.types import Mesh

# Largest group first: the first whose every rotation maps the surface onto itself wins.
_CANDIDATES = ("cube", "square-prism-x", "square-prism-y", "square-prism-z", "box", "flip-x", "flip-y", "flip-z")


def detect_symmetry(mesh: Mesh, tolerance: float | None = None, samples: int = 3000, seed: int = 0) -> str:
    """The name of the largest candidate group leaving the mesh's surface in place (within
    `tolerance`, default 2% of the diagonal or three sample spacings if larger, as the 99.5th
    percentile of nearest distances), or "none"."""
    rng = np.random.default_rng(seed)
    points, _ = sample_surface(mesh, samples, rng)
    diameter = float(np.linalg.norm(np.ptp(mesh.vertices, axis=0)))
    reference, _ = sample_surface(mesh, 4 * samples, rng)
    spacing = float(np.median(cKDTree(reference).query(reference, k=2)[0][:, 1]))
    tol = max(0.02 * diameter, 3 * spacing) if tolerance is None else tolerance
    tree = cKDTree(reference)
    cache: dict[bytes, bool] = {}

    def keeps(rot: np.ndarray) -> bool:
        key = np.round(rot).astype(np.int8).tobytes()
        if key not in cache:
            d, _ = tree.query(points @ rot.T, k=1)
            cache[key] = bool(np.percentile(d, 99.5) < tol)
        return cache[key]

    for name in _CANDIDATES:
        if all(keeps(g) for g in SYMMETRIES[name].rotations):
            return name
    return "none"
