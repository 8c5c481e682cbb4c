"""Estimates that the objects' own models must agree with: a jointed part (a drawer) sits on
its joint on what it is jointed to (its cabinet), and the two cannot overlap.

Seen from the front, a cabinet with its drawer's points cut out is a box open at the front; its
front and its back look alike, and registration turns it a half turn in about one scene in five
(docs/results/perception.md). The drawer's estimate tells the two apart: turned, the cabinet's
slide runs out of its back, far from the drawer, and its back wall stands where the drawer's
front panel is. The anchor is tried turned about its own vertical by each turn that maps its
bounding box onto itself: where the part's model gives its joint, the turn that puts the part
back on its joint is taken; else, or where none does, the turn that leaves the two apart.
"""

from __future__ import annotations

import numpy as np

from foci_core.geometry.frames import box_turns
from foci_core.geometry.se3 import Pose
from foci_core.perception.pointcloud import sample_surface
from foci_core.types import Mesh, TaskSpec

OVERLAP = 0.02  # share of the part's surface inside its anchor's model above which they overlap
# A turn is taken only where it leaves them clear apart, not merely less overlapped: a tap's
# handle sits on its stem and overlaps its base in every turn (7-9 % as it stands, 1.5-2 %
# turned a half turn round), where a cabinet turned right leaves its drawer wholly outside (0 %).
APART = 0.005
# A part whose origin stays this near its joint's path (m) sits on its anchor as its model has it;
# estimates are good to a few millimetres, and a box turned about its centre moves a joint set
# off that centre by twice its offset (a tap's column, 2-4 cm from its box's centre).
ON_JOINT = 0.01
SAMPLES = 3000  # surface points of the part tested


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


def apart_by_their_models(
    task: TaskSpec, estimates: dict[str, Pose], mesh_of, seed: int = 0
) -> dict[str, tuple[Pose, float, float, str]]:
    """The anchors to take turned: name -> (turned pose, before, after, rule). Where the part's
    model gives its joint on the anchor (rule "joint"), before and after are how far (m) the
    part's estimate stays off the joint's path with the anchor as estimated and as turned: a
    turn is taken that brings the part onto its joint (within ON_JOINT) where it was off. Else,
    or where no turn does so (the part's own estimate may be the one that is off), rule
    "overlap": the share of the part's surface inside the anchor's model, and a turn is taken
    that leaves them apart. `mesh_of(name)` gives an object's model in its own frame."""
    rng = np.random.default_rng(seed)
    out: dict[str, tuple[Pose, float, float, str]] = {}
    for part, anchor in task.jointed_pairs():
        if part not in estimates or anchor not in estimates:
            continue
        part_mesh, anchor_mesh = mesh_of(part), mesh_of(anchor)
        if part_mesh is None or anchor_mesh is None:
            continue
        turned = [estimates[anchor] @ turn for turn in box_turns(anchor_mesh)]
        joint = part_mesh.joint
        if joint is not None and joint.parent == anchor:

            def off(pose: Pose, joint=joint, at=estimates[part]) -> float:
                return joint.nearest(pose.inv() @ at)[1]  # the origin's offset: a symmetric part's turn aside

            before = off(estimates[anchor])
            if before <= ON_JOINT:
                continue
            offs = [off(pose) for pose in turned]
            best = int(np.argmin(offs))
            if offs[best] <= ON_JOINT:
                out[anchor] = (turned[best], before, offs[best], "joint")
                continue
        solid = _Solid(anchor_mesh)
        points = estimates[part].apply(sample_surface(part_mesh, SAMPLES, rng)[0])  # world

        def overlap(pose: Pose, points=points, solid=solid) -> float:
            return solid.inside(pose.inv().apply(points))

        before = overlap(estimates[anchor])
        if before <= OVERLAP:
            continue
        scores = [overlap(pose) for pose in turned]
        best = int(np.argmin(scores))
        if scores[best] <= APART:
            out[anchor] = (turned[best], before, scores[best], "overlap")
    return out
