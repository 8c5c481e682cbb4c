"""The model side of a registration: the mesh's outer surface sampled and voxelised at a fine
and a coarse level, its FPFH features, its large planar faces, its colours and the rotations
that map its bounding box onto itself. Built once per mesh (the estimator caches it)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from foci_core.perception.pointcloud import sample_surface
from foci_core.types import Mesh

from ..config import RegistrationConfig
from .colour import color_palette, surface_labels
from .icp import NearestGrid
from .levels import Level, build_level, fpfh, require_open3d
from .planes import Plane, model_faces


@dataclass
class Model:
    fine: Level  # object frame
    coarse: Level  # twice the voxel: the many hypotheses are first sorted out on this one
    raycaster: object  # open3d RaycastingScene of the mesh, object frame
    features: np.ndarray  # (M, 33) FPFH of the fine level
    diameter: float
    centre: np.ndarray  # centre of the bounding box, object frame
    envelope: np.ndarray  # (K, 3, 3) rotations mapping the bounding box onto itself
    grid: NearestGrid  # nearest coarse-level point, for the many-start coarse ICP
    palette: np.ndarray | None = None  # (P >= 2, 2) chromaticities of the mesh's colours, or None
    faces: list[Plane] | None = None  # large planar faces of the outer surface, largest first

    @property
    def voxel(self) -> float:
        return self.fine.voxel


def coarse_distance(diameter: float, voxel: float) -> float:
    """Correspondence reach of the coarse ICP: wide, since the starts are rough."""
    return max(4 * voxel, 0.25 * diameter)


def outer_surface(
    mesh: Mesh, points: np.ndarray, normals: np.ndarray, diameter: float
) -> tuple[np.ndarray, np.ndarray]:
    """The surface samples that lie on the outside of the solid.

    Meshes built from several overlapping parts (a simulator's box primitives) have faces inside
    the solid that no camera can see; left in, they would make every pose look partly unobserved.
    A ray leaving such a face along its outward normal starts inside another part, so the first
    face it meets is met from behind; from an outer face it escapes or meets a face from the front.
    """
    o3d = require_open3d()
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(np.asarray(mesh.vertices, dtype=np.float32), np.asarray(mesh.faces, dtype=np.uint32))
    start = points + (1e-5 + 1e-4 * diameter) * normals
    hit = scene.cast_rays(o3d.core.Tensor(np.hstack([start, normals]).astype(np.float32)))
    met = np.isfinite(hit["t_hit"].numpy())
    hit_normals = hit["primitive_normals"].numpy()
    from_behind = met & (np.einsum("ij,ij->i", hit_normals, normals) > 0)
    if np.mean(from_behind) > 0.95:  # wound inwards after all: keep everything rather than nothing
        return points, normals
    return points[~from_behind], normals[~from_behind]


def envelope_rotations(extent: np.ndarray, tolerance: float = 0.05) -> np.ndarray:
    """Rotations mapping a bounding box of these extents onto itself (sides within `tolerance`
    count as equal). A pose and its turns by these look alike from far; only details (a hole, a
    prong, a handle) tell them apart, so each is tried before the refinement."""
    from foci_core.geometry.symmetry import box_rotations

    return box_rotations(extent, tolerance)


def build_model(mesh: Mesh, cfg: RegistrationConfig) -> Model:
    extent = np.ptp(np.asarray(mesh.vertices, dtype=np.float64), axis=0)
    diameter = float(np.linalg.norm(extent))
    voxel = cfg.voxel_size or float(np.clip(diameter / 40.0, cfg.min_voxel, cfg.max_voxel))
    rng = np.random.default_rng(cfg.seed)
    samples, normals = sample_surface(mesh, cfg.model_points, rng)
    samples, normals = outer_surface(mesh, samples, normals, diameter)
    faces = model_faces(samples, normals, voxel, cfg.plane_faces)
    fine, coarse = build_level(samples, voxel, normals), build_level(samples, 2 * voxel, normals)
    raycaster = require_open3d().t.geometry.RaycastingScene()
    raycaster.add_triangles(np.asarray(mesh.vertices, dtype=np.float32), np.asarray(mesh.faces, dtype=np.uint32))
    lo, hi = np.min(mesh.vertices, axis=0), np.max(mesh.vertices, axis=0)
    grid = NearestGrid(coarse.points, coarse_distance(diameter, voxel), voxel)
    palette = None
    if cfg.use_color and mesh.vertex_colors is not None and len(mesh.vertex_colors) == len(mesh.vertices):
        palette = color_palette(mesh.vertex_colors)
    if palette is not None:
        fine.labels = surface_labels(raycaster, mesh, palette, fine.points)
        coarse.labels = surface_labels(raycaster, mesh, palette, coarse.points)
    return Model(
        fine,
        coarse,
        raycaster,
        fpfh(fine.cloud, voxel),
        diameter,
        0.5 * (lo + hi),
        envelope_rotations(hi - lo),
        grid,
        palette,
        faces,
    )
