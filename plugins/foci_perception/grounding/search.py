"""Cues that tell which cluster is which object: size (a cluster's extents against its model's),
colour (its chromaticity against the model's colours) and shape (a registration's fit), and the
colour split of a cluster in which several objects touch.

Sizes: a cluster stands on the table, so its height over the plane is the object's whole height
however little of its sides is seen, and its footprint is the smallest rectangle about the
vertical holding its points. Colours are compared as chromaticities in linear light
(`registration.colour.chromaticity`), which shading leaves put.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from foci_core.types import Mesh

from ..registration.colour import chromaticity

_SAME_HUE = 0.03  # model colours closer than this are one
_PERMUTATIONS = tuple(itertools.permutations(range(3)))
_STANDING = 0.015  # a cluster reaching this close to the table stands on it (m)
_ANGLES = np.radians(np.arange(0.0, 90.0, 5.0))
SCALE_STEPS = 13  # model sizes tried across a `scales` range
SCALED_WITHIN = 0.01  # m: how fast a size cue falls inside its tolerance where the size is free
# m: how much higher than its model a standing object may measure, unpenalised by the graded cue:
# a scene just reset may hold an object still falling onto the table (ManiSkill drops
# PullCubeTool's cube from 5 mm), and a real one may rest on a mat or a rim
PROUD = 0.003


@dataclass
class ModelCue:
    """What a model says about how its object looks: sorted extents and its colours."""

    extents: np.ndarray  # (3,) ascending
    palette: np.ndarray | None  # (K, 2) chromaticities of its colours; None: no colours known
    diameter: float


def model_cue(mesh: Mesh) -> ModelCue:
    vertices = np.asarray(mesh.vertices, float)
    extents = np.sort(np.ptp(vertices, axis=0))
    palette = None
    if mesh.vertex_colors is not None and len(mesh.vertex_colors):
        chroma, bright = chromaticity(np.unique(np.asarray(mesh.vertex_colors, np.uint8).reshape(-1, 3), axis=0))
        chroma = chroma[bright] if bright.any() else chroma
        kept: list[np.ndarray] = []
        for c in chroma:
            if all(np.linalg.norm(c - k) > _SAME_HUE for k in kept):
                kept.append(c)
        palette = np.array(kept)
    return ModelCue(extents, palette, float(np.linalg.norm(np.ptp(vertices, axis=0))))


def cluster_extents(points: np.ndarray, heights: np.ndarray, held: bool = False) -> np.ndarray:
    """(3,) ascending: the smallest xy rectangle (over turns about the vertical) and the height:
    from the table where the cluster stands on it (its foot may be hidden), else its own (a
    drawer in its cabinet, a lever on its column, an object lifted); for a cluster `held` in the
    gripper (which may tilt it, down to the table), its box along its principal axes where that
    one is the smaller. Only held: a fixture off the table (a wall plate seen in part) has
    principal axes across its corners, and its box about the vertical is the right one."""
    xy = points[:, :2] - points[:, :2].mean(axis=0)
    c, s = np.cos(_ANGLES), np.sin(_ANGLES)
    u = xy @ np.stack([c, s])  # (N, A)
    v = xy @ np.stack([-s, c])
    width, depth = np.ptp(u, axis=0), np.ptp(v, axis=0)
    best = int(np.argmin(width * depth))
    standing = float(heights.min()) < _STANDING and not held
    height = max(float(heights.max()), 0.0) if standing else float(np.ptp(heights))
    upright = np.sort([width[best], depth[best], height])
    if not held or len(points) < 4:
        return upright
    # in the fingers an object may be tilted (a peg turned in a slip): the box along its
    # principal axes where that is the smaller, since the box about the vertical then holds the tilt
    centred = points - points.mean(axis=0)
    _, axes = np.linalg.eigh(centred.T @ centred)
    along = np.sort(np.ptp(centred @ axes, axis=0))
    return along if np.prod(along) < np.prod(upright) else upright


def standing_axis(extents: np.ndarray, heights: np.ndarray, held: bool = False) -> int | None:
    """The index of `cluster_extents`' extents that is the cluster's height from the table, where
    it stands on the table (and is not held); None where it does not."""
    if held or float(heights.min()) >= _STANDING:
        return None
    return int(np.argmin(np.abs(extents - max(float(heights.max()), 0.0))))


def size_score(
    cluster: np.ndarray,
    model: np.ndarray,
    tolerance: float,
    scales: tuple[float, float] | None = None,
    hidden: float = 1.0,
    within: float = 0.0,
    exact: int | None = None,
) -> float:
    """1 where the cluster's extents fit the model's in some order within `tolerance`. A cluster
    larger than its model falls off fast (it cannot be that object alone); a smaller one slowly,
    and along one axis not until `hidden` of the model's extent there is missing: a single view
    may miss an object's depth (a drawer inside its cabinet shows only its front: 1), while an
    object standing free shows at least part of its top (less). With `within` > 0 the score also
    falls, gently, inside the tolerance (exp(-(d / within)^2) over the differences d, the unseen
    axis's shortfall left out): the nearer fit wins a tie. With `scales` (min, max), the model may
    be any size between those times its own (objects of another size than their models): the best
    of them counts, graded by SCALED_WITHIN, since a free size makes the tolerance's box so wide
    that a box of other proportions (a cluster of 3 x 5 x 6 cm against a 4 cm cube) fits as well
    as a cube does. `exact`: the index of the cluster's extent that is its height measured from
    the table (`standing_axis`), which a view does not miss, so the unseen axis is another."""
    if scales is not None:
        return max(
            size_score(cluster, model * s, tolerance, None, hidden, SCALED_WITHIN, exact)
            for s in np.linspace(*scales, SCALE_STEPS)
        )
    best = 0.0
    for order in _PERMUTATIONS:
        ordered = model[list(order)]
        diff = cluster - ordered
        excess = np.maximum(diff - tolerance, 0.0)
        deficit = np.maximum(-diff - tolerance, 0.0)
        short = -diff if exact is None else np.where(np.arange(3) == exact, -np.inf, -diff)
        unseen = int(np.argmax(short))
        deficit[unseen] = max(deficit[unseen] - hidden * ordered[unseen], 0.0)
        fit = float(np.exp(-np.sum((excess / 0.01) ** 2) - np.sum((deficit / 0.05) ** 2)))
        if within > 0:
            near = diff.copy()
            near[unseen] = max(near[unseen], 0.0)  # the axis the view may miss
            if exact is not None:  # its height from the table: it may stand a little proud of it
                near[exact] = min(near[exact], max(near[exact] - PROUD, 0.0))
            fit *= float(np.exp(-np.sum((near / within) ** 2)))
        best = max(best, fit)
    return best


def best_scale(
    cluster: np.ndarray,
    model: np.ndarray,
    tolerance: float,
    scales: tuple[float, float],
    hidden: float = 1.0,
    exact: int | None = None,
) -> float:
    """The size, as times the model's own within `scales`, at which the model fits the cluster's
    extents best: the middle of the best-scoring sizes of a fine grid (a size cue is flat within
    its tolerance, so its middle is the likeliest). With `exact` (the cluster's height from the
    table, `standing_axis`) the cue is the graded one, so the size follows the extents the view
    measures best rather than the middle of the tolerance's box (a cube standing a little proud
    of the table is not taken for a larger one)."""
    grid = np.linspace(*scales, 4 * SCALE_STEPS)
    within = 0.0 if exact is None else SCALED_WITHIN
    fits = np.array([size_score(cluster, model * s, tolerance, None, hidden, within, exact) for s in grid])
    return float(np.median(grid[fits >= fits.max() - 1e-3]))


def palette_distance(chroma: np.ndarray, palette: np.ndarray) -> np.ndarray:
    """(N,) distance of each chromaticity to the nearest palette colour."""
    return np.min(np.linalg.norm(chroma[:, None] - palette[None], axis=2), axis=1)


def colour_score(chroma: np.ndarray, bright: np.ndarray, cue: ModelCue, sigma: float, floor: float) -> float:
    """floor + (1 - floor) * exp(-(d / sigma)^2), d the median distance of the bright points'
    chromaticities to the model's colours; 1 when either side has no colour."""
    if cue.palette is None or not bright.any():
        return 1.0
    d = float(np.median(palette_distance(chroma[bright], cue.palette)))
    return floor + (1.0 - floor) * float(np.exp(-((d / sigma) ** 2)))


def colour_split(
    points: np.ndarray,
    chroma: np.ndarray,
    bright: np.ndarray,
    cues: dict[str, ModelCue],
    sigma: float,
    min_share: float = 0.005,
    min_points: int = 15,
) -> dict[str, np.ndarray] | None:
    """The cluster cut into the objects whose colours it holds, where at least two objects each
    own enough of its points by a colour no other object has (a red cube on a green one, a
    drawer in its cabinet); None otherwise. Points of no decisive colour go with the nearest
    decided point. Returns object -> indices into `points`."""
    names = [n for n, c in cues.items() if c.palette is not None]
    if len(names) < 2 or not bright.any():
        return None
    distance = np.stack([palette_distance(chroma, cues[n].palette) for n in names], axis=1)  # (N, O)
    order = np.sort(distance, axis=1)
    nearest = np.argmin(distance, axis=1)
    decided = bright & (order[:, 0] < 2 * sigma) & (order[:, 1] - order[:, 0] > 0.5 * sigma)
    counts = np.bincount(nearest[decided], minlength=len(names))
    owners = [i for i in range(len(names)) if counts[i] >= max(min_points, min_share * len(points))]
    if len(owners) < 2:
        return None
    keep = decided & np.isin(nearest, owners)
    _, index = cKDTree(points[keep]).query(points, k=1)
    label = nearest[keep][index]
    return {names[i]: np.nonzero(label == i)[0] for i in owners}
