"""Functional object frames: the frame an interaction relates to, found on the object's model.

A box whose hole is drawn anew each episode cannot carry one demonstration's goal in a frame at
the box's centre; in a frame at the hole it can. A task declares per object which frame its
interactions use (`TaskSpec.frames`, object -> kind below); the kind is a function of the mesh
alone, so it is found on whatever model the robot has of the object (the known-model assumption)
and every pose estimator that returns the mesh's pose returns the functional frame's pose once
the mesh is expressed in it (`express_in`).

Kinds:
- ``through-hole-x``: a hole through the object along its x axis; the frame at the hole's centre
  (in y and z, where no face covers the object's outline seen along x) on the object's x = 0
  plane, axes as the object's.
- ``hole-entry-x``: the same hole's mouth on the object's -x face (where a peg moving along +x
  enters): the frame at the hole's centre in y and z on that face, axes as the object's. A peg
  whose middle is placed at the mouth has its grasp (near the middle) at the same distance
  from the face whatever the episode's box depth.
- ``end+x`` / ``end-x``: the object's end face along +x / -x (a peg's head, a plug's tip): the
  frame at the centre of that end, axes as the object's.
- ``top-end+x``: the top edge of the object's +x end face: the frame at that face's centre in y,
  at the mesh's highest z, axes as the object's. A cabinet's drawers are placed from its top
  and front, so a drawer keeps its place in this frame when the cabinet is built larger.
- ``centre``: the centre of the mesh's bounding box, axes as the object's: the centre of
  symmetry of an object whose model origin lies elsewhere (a receptacle plate whose origin is on
  its front face looks the same turned front to back about its centre; `foci_core.geometry.symmetry`
  folds such turns about the frame's origin).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from foci_core.errors import FociError
from foci_core.geometry.se3 import Pose, axis_angle_to_matrix
from foci_core.types import Mesh

_HOLE_GRID = 400  # cells per side of the outline raster (0.25 mm on a 10 cm face)


def _hole_centre_yz(mesh: Mesh) -> np.ndarray:
    """The (y, z) centre of the hole seen through the mesh along x: raster the outline in (y, z)
    with every triangle's projection; the cells no triangle covers inside the outline's box are
    the hole (faces along x project to lines and cover nothing)."""
    v = np.asarray(mesh.vertices, float)
    lo, hi = v[:, 1:].min(axis=0), v[:, 1:].max(axis=0)
    ys = np.linspace(lo[0], hi[0], _HOLE_GRID)
    zs = np.linspace(lo[1], hi[1], _HOLE_GRID)
    grid = np.stack(np.meshgrid(ys, zs, indexing="ij"), axis=-1).reshape(-1, 2)
    covered = np.zeros(len(grid), bool)
    for tri in v[np.asarray(mesh.faces)][:, :, 1:]:  # (3, 2) projected corners
        a, b, c = tri
        det = (b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1])
        if abs(det) < 1e-12:
            continue  # a face along x: seen edge-on
        d = grid - a
        u = (d[:, 0] * (c[1] - a[1]) - (c[0] - a[0]) * d[:, 1]) / det
        w = ((b[0] - a[0]) * d[:, 1] - d[:, 0] * (b[1] - a[1])) / det
        covered |= (u >= -1e-9) & (w >= -1e-9) & (u + w <= 1 + 1e-9)
    free = ~covered.reshape(_HOLE_GRID, _HOLE_GRID)
    free[[0, -1], :] = free[:, [0, -1]] = False  # the outline's own border is not a hole
    if not free.any():
        raise FociError("the mesh has no hole through it along x")
    return grid.reshape(_HOLE_GRID, _HOLE_GRID, 2)[free].mean(axis=0)


def through_hole_x(mesh: Mesh) -> Pose:
    """The hole's centre in (y, z) on the mesh's x = 0 plane."""
    return Pose.from_rt(None, np.array([0.0, *_hole_centre_yz(mesh)]))


def hole_entry_x(mesh: Mesh) -> Pose:
    """The hole's centre in (y, z) on the mesh's -x face."""
    x = float(np.asarray(mesh.vertices, float)[:, 0].min())
    return Pose.from_rt(None, np.array([x, *_hole_centre_yz(mesh)]))


def _end_face(mesh: Mesh, sign: float) -> tuple[float, np.ndarray]:
    """(x, vertices) of the mesh's end face along +x (sign > 0) or -x, within 0.1 mm."""
    v = np.asarray(mesh.vertices, float)
    x = float(v[:, 0].max() if sign > 0 else v[:, 0].min())
    return x, v[np.abs(v[:, 0] - x) < 1e-4]


def _end(sign: float) -> Callable[[Mesh], Pose]:
    def end(mesh: Mesh) -> Pose:
        x, face = _end_face(mesh, sign)
        centre = 0.5 * (face.min(axis=0) + face.max(axis=0))
        return Pose.from_rt(None, np.array([x, centre[1], centre[2]]))

    end.__doc__ = f"The centre of the mesh's end face along {'+' if sign > 0 else '-'}x."
    return end


def top_end_x(mesh: Mesh) -> Pose:
    """The top edge of the mesh's +x end face: its centre in y, at the mesh's top."""
    x, face = _end_face(mesh, 1.0)
    top = float(np.asarray(mesh.vertices, float)[:, 2].max())
    return Pose.from_rt(None, np.array([x, 0.5 * (face[:, 1].min() + face[:, 1].max()), top]))


def centre(mesh: Mesh) -> Pose:
    """The centre of the mesh's bounding box."""
    v = np.asarray(mesh.vertices, float)
    return Pose.from_rt(None, 0.5 * (v.min(axis=0) + v.max(axis=0)))


FRAME_KINDS: dict[str, Callable[[Mesh], Pose]] = {
    "centre": centre,
    "through-hole-x": through_hole_x,
    "hole-entry-x": hole_entry_x,
    "end+x": _end(1.0),
    "end-x": _end(-1.0),
    "top-end+x": top_end_x,
}


def frame_offset(kind: str, mesh: Mesh) -> Pose:
    """The functional frame `kind` of `mesh`, in the mesh's own frame."""
    try:
        find = FRAME_KINDS[kind]
    except KeyError:
        raise FociError(f"unknown object frame '{kind}'; known: {', '.join(FRAME_KINDS)}") from None
    return find(mesh)


def express_in(mesh: Mesh, offset: Pose) -> Mesh:
    """`mesh` with its vertices in the frame `offset` (given in the mesh's frame). A joint's
    child side follows; its parent side is the parent's model, re-expressed with the parent."""
    inv = offset.inv().matrix
    vertices = np.asarray(mesh.vertices, float) @ inv[:3, :3].T + inv[:3, 3]
    joint = None if mesh.joint is None else replace(mesh.joint, in_child=offset.inv() @ mesh.joint.in_child)
    return Mesh(vertices, mesh.faces, vertex_colors=mesh.vertex_colors, joint=joint)


SQUARE = 0.01  # bounding-box sides equal to within this (m): the quarter turns map it onto itself


def box_turns(mesh: Mesh) -> list[Pose]:
    """The turns about the mesh's own vertical through its bounding box's centre that map the
    box onto itself (a half turn; the quarter turns too where the box is square): the poses a
    box-like model seen from one side is most often confused with."""
    vertices = np.asarray(mesh.vertices, float)
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    centre, size = (lo + hi) / 2, hi - lo
    angles = [np.pi] + ([np.pi / 2, -np.pi / 2] if abs(size[0] - size[1]) < SQUARE else [])
    out = []
    for angle in angles:
        turn = axis_angle_to_matrix(np.array([0.0, 0.0, angle]))
        out.append(Pose.from_rt(turn, centre - turn @ centre))
    return out
