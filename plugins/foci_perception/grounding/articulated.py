"""A jointed part and its anchor seen as one cluster (a drawer flush in its cabinet, a tap's
lever on its column, both painted alike): fitted as the articulated model they are, the
anchor's pose with the joint's value, not as two bodies each fitted alone.

Alone, the anchor's fit takes the part's points (a cabinet's open front is where the drawer's
front panel is) and the part's fit covers too little of what is left to cut the cluster. The
two models joined at a value of the joint are one rigid body: that body is registered at a few
values across the joint's range, the best kept, and the value then refined with the anchor's
pose held, by how near the cluster's points lie to the joined surface.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from foci_core.geometry.frames import box_turns
from foci_core.geometry.se3 import Pose, rotation_angle
from foci_core.types import Joint, Mesh

COARSE_STEPS = {"prismatic": 5, "revolute": 8}  # values of the joint registered across its range
FINE_STEPS = 21  # values of the joint tried across its range, then as many halved about the best
NEAR = 0.02  # m: a point farther than this from the joined surface counts as this far
SPREAD_POINTS = 1500  # the cluster's points the spread is measured on (every k-th)
SAME_POSE = (0.01, np.radians(5.0))  # (m, rad): registered poses this close are tried once


def joined(anchor: Mesh, part: Mesh, joint: Joint, value: float) -> Mesh:
    """The anchor's model with the part's on it at joint value `value`, in the anchor's frame."""
    vertices = np.concatenate(
        [np.asarray(anchor.vertices, float), joint.child_in_parent(value).apply(np.asarray(part.vertices, float))]
    )
    faces = np.concatenate([np.asarray(anchor.faces), np.asarray(part.faces) + len(anchor.vertices)])
    colors = None
    if anchor.vertex_colors is not None and part.vertex_colors is not None:
        colors = np.concatenate([anchor.vertex_colors, part.vertex_colors])
    return Mesh(vertices, faces, vertex_colors=colors)


def fit_articulated(
    points: np.ndarray,
    anchor: Mesh,
    part: Mesh,
    joint: Joint,
    register: Callable[[np.ndarray, Mesh], tuple[float, Pose] | None],
    distance: Callable[[np.ndarray, Mesh, Pose], np.ndarray],
) -> tuple[Pose, float, float] | None:
    """(anchor's world pose, joint value, cover of the joined fit) for the cluster `points`, or
    None where no value's joined model registers. `register(points, mesh)` gives (cover, pose)
    or None; `distance(points, mesh, pose)` each point's distance to the posed model's surface.

    Each registered pose is also tried with the anchor turned by its box's turns: a cabinet seen
    from the front, its drawer flush, is a closed box either way round, and only the handle, a
    few per cent of the points, tells which way; the spread of the points about the joined
    surface, searched over the joint's whole range, counts them."""
    low, high = joint.span()
    sample = points[:: max(1, len(points) // SPREAD_POINTS)]
    best: tuple[float, Pose, float, float] | None = None  # (spread, pose, value, cover)
    tried: list[Pose] = []
    for coarse in np.linspace(low, high, COARSE_STEPS[joint.kind]):
        fit = register(points, joined(anchor, part, joint, float(coarse)))
        if fit is None:
            continue
        cover, registered = fit
        for pose in [registered] + [registered @ turn for turn in box_turns(anchor)]:
            if any(_same(pose, other) for other in tried):
                continue
            tried.append(pose)
            on_anchor = np.minimum(distance(sample, anchor, pose), NEAR)

            def spread(value: float, pose=pose, on_anchor=on_anchor) -> float:
                on_part = np.minimum(distance(sample, part, pose @ joint.child_in_parent(value)), NEAR)
                return float(np.mean(np.minimum(on_anchor, on_part)))

            value, least = _least(spread, low, high)
            if best is None or least < best[0]:
                best = (least, pose, value, cover)
    if best is None:
        return None
    return best[1], best[2], best[3]


def _least(spread: Callable[[float], float], low: float, high: float) -> tuple[float, float]:
    """(value, spread) least over the range: a grid, then a finer one about its best."""
    grid = np.linspace(low, high, FINE_STEPS)
    k = int(np.argmin([spread(float(v)) for v in grid]))
    fine = np.linspace(grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)], FINE_STEPS // 2)
    spreads = [spread(float(v)) for v in fine]
    k = int(np.argmin(spreads))
    return float(fine[k]), spreads[k]


def _same(a: Pose, b: Pose) -> bool:
    delta = a.inv() @ b
    angle = rotation_angle(delta.rotation)
    return bool(np.linalg.norm(delta.translation) < SAME_POSE[0] and angle < SAME_POSE[1])
