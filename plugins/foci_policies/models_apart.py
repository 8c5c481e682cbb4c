"""Estimates that the objects' own models must agree with: a jointed part (a drawer) and what it
is jointed to (its cabinet) cannot overlap.

Seen from the front, a cabinet with its drawer's points cut out is a box open at the front; its
front and its back look alike, and registration turns it a half turn in about one scene in five
(docs/results/perception.md). The drawer's estimate tells the two apart: turned, the cabinet's
back wall stands where the drawer's front panel is. Where the part's model overlaps its anchor's,
the anchor is tried turned about its own vertical by each turn that maps its bounding box onto
itself, and the turn that leaves them apart is taken.
"""

from __future__ import annotations

import numpy as np

from foci_core.geometry.se3 import Pose, axis_angle_to_matrix
from foci_core.perception.pointcloud import sample_surface
from foci_core.types import GRIPPER, InteractionKind, Mesh, TaskSpec

OVERLAP = 0.02  # share of the part's surface inside its anchor's model above which they overlap
# A turn is taken only where it leaves them clear apart, not merely less overlapped: a tap's
# handle sits on its stem and overlaps its base in every turn (7-9 % as it stands, 1.5-2 %
# turned a half turn round), where a cabinet turned right leaves its drawer wholly outside (0 %).
APART = 0.005
SAMPLES = 3000  # surface points of the part tested
SQUARE = 0.01  # bounding-box sides equal to within this (m): the quarter turns map it onto itself


def jointed_pairs(task: TaskSpec) -> list[tuple[str, str]]:
    """(part, anchor): each jointed object and what its subtasks move it against."""
    pairs = []
    for spec in task.subtasks:
        pair = (spec.source, spec.target)
        if spec.kind == InteractionKind.OOI and spec.source in task.jointed and GRIPPER not in pair:
            if pair not in pairs:
                pairs.append(pair)
    return pairs


class _Solid:
    """Which points lie inside a closed mesh (open3d's ray casting), in the mesh's frame."""

    def __init__(self, mesh: Mesh):
        import open3d as o3d

        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(
            o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)), o3d.core.Tensor(np.asarray(mesh.faces, np.uint32))
        )

    def inside(self, points: np.ndarray) -> float:
        import open3d as o3d

        occupied = self.scene.compute_occupancy(o3d.core.Tensor(points.astype(np.float32)))
        return float(occupied.numpy().mean())


def _upright_turns(mesh: Mesh) -> list[Pose]:
    """The turns about the mesh's own vertical through its bounding box's centre that map the
    box onto itself (a half turn; the quarter turns too where the box is square)."""
    lo, hi = np.asarray(mesh.vertices, float).min(axis=0), np.asarray(mesh.vertices, float).max(axis=0)
    centre, size = (lo + hi) / 2, hi - lo
    angles = [np.pi] + ([np.pi / 2, -np.pi / 2] if abs(size[0] - size[1]) < SQUARE else [])
    out = []
    for angle in angles:
        turn = axis_angle_to_matrix(np.array([0.0, 0.0, angle]))
        out.append(Pose.from_rt(turn, centre - turn @ centre))
    return out


def apart_by_their_models(
    task: TaskSpec, estimates: dict[str, Pose], mesh_of, seed: int = 0
) -> dict[str, tuple[Pose, float, float]]:
    """The anchors to take turned: name -> (turned pose, overlap before, overlap after), where a
    jointed part's model overlaps its anchor's at the estimates and a turn of the anchor leaves
    them apart. `mesh_of(name)` gives an object's model in its own frame."""
    rng = np.random.default_rng(seed)
    out: dict[str, tuple[Pose, float, float]] = {}
    for part, anchor in jointed_pairs(task):
        if part not in estimates or anchor not in estimates:
            continue
        part_mesh, anchor_mesh = mesh_of(part), mesh_of(anchor)
        if part_mesh is None or anchor_mesh is None:
            continue
        solid = _Solid(anchor_mesh)
        points = estimates[part].apply(sample_surface(part_mesh, SAMPLES, rng)[0])  # world

        def overlap(pose: Pose, points=points, solid=solid) -> float:
            return solid.inside(pose.inv().apply(points))

        before = overlap(estimates[anchor])
        if before <= OVERLAP:
            continue
        turned = [estimates[anchor] @ turn for turn in _upright_turns(anchor_mesh)]
        scores = [overlap(pose) for pose in turned]
        best = int(np.argmin(scores))
        if scores[best] <= APART:
            out[anchor] = (turned[best], before, scores[best])
    return out
