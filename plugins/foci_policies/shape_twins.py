"""The poses of an object that its shape alone cannot tell apart: the turns about its box centre
that map its surface onto itself (a peg's ends, which only their colours tell apart)."""

from __future__ import annotations

import numpy as np

from foci_core.geometry.se3 import Pose, rotation_angle
from foci_core.geometry.symmetry import box_rotations
from foci_core.perception.pointcloud import sample_surface
from foci_core.types import Mesh

_SAMPLES = 3000
_TWINS: dict[bytes, list[np.ndarray]] = {}  # per mesh geometry, for the process


def shape_twins(mesh: Mesh) -> list[np.ndarray]:
    """4x4 transforms T in the object's frame, not the identity, with the surface posed at
    pose @ T the same surface as at pose: rotations of the bounding box onto itself about its
    centre under which every surface sample stays on the surface (to float precision)."""
    key = mesh.geometry_key()
    if key in _TWINS:
        return _TWINS[key]
    import open3d as o3d

    vertices = np.asarray(mesh.vertices, np.float64)
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    centre, extent = 0.5 * (lo + hi), hi - lo
    diameter = float(np.linalg.norm(extent))
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(vertices.astype(np.float32), np.asarray(mesh.faces, np.uint32))
    samples, _ = sample_surface(mesh, _SAMPLES, np.random.default_rng(0))
    twins = []
    for g in box_rotations(extent, 0.02):
        if np.allclose(g, np.eye(3)):
            continue
        mapped = (samples - centre) @ g.T + centre
        off = scene.compute_distance(o3d.core.Tensor(mapped.astype(np.float32))).numpy()
        if float(np.max(off)) < 1e-4 * diameter + 1e-6:
            turn = np.eye(4)
            turn[:3, :3], turn[:3, 3] = g, centre - g @ centre
            twins.append(turn)
    _TWINS[key] = twins
    return twins


def twin_nearest(pose: Pose, reference: Pose, mesh: Mesh) -> Pose:
    """Of `pose` and its shape twins, the one whose rotation is nearest `reference`'s."""
    candidates = [pose, *(pose @ Pose(turn) for turn in shape_twins(mesh))]
    angles = [float(rotation_angle(reference.rotation.T @ c.rotation)) for c in candidates]
    return candidates[int(np.argmin(angles))]
