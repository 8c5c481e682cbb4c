"""Closed box meshes for the tests that need an object model without a simulator."""

from __future__ import annotations

import numpy as np

from foci_core.types import Mesh

CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
# two outward-facing triangles per face of the cube CORNERS spans
FACES = np.array(
    [
        [0, 1, 3],
        [0, 3, 2],
        [4, 6, 7],
        [4, 7, 5],
        [0, 4, 5],
        [0, 5, 1],
        [2, 3, 7],
        [2, 7, 6],
        [0, 2, 6],
        [0, 6, 4],
        [1, 5, 7],
        [1, 7, 3],
    ]
)


def boxes(*specs) -> Mesh:
    """One mesh of closed boxes, each given as (centre, half size) in the mesh's frame."""
    vertices = [np.asarray(centre, float) + CORNERS * np.asarray(half, float) for centre, half in specs]
    faces = [FACES + 8 * i for i in range(len(specs))]
    return Mesh(np.concatenate(vertices), np.concatenate(faces))


def open_box(d: float, w: float, h: float, t: float) -> Mesh:
    """A cabinet of half depth `d`, half width `w`, height `h` and walls `t` thick, standing on
    z = 0: its back wall at -x, open at the front (+x)."""
    return boxes(
        ((-d + t / 2, 0, h / 2), (t / 2, w, h / 2)),
        ((0, w - t / 2, h / 2), (d, t / 2, h / 2)),
        ((0, -w + t / 2, h / 2), (d, t / 2, h / 2)),
        ((0, 0, t / 2), (d, w - t, t / 2)),
        ((0, 0, h - t / 2), (d, w - t, t / 2)),
    )
