"""Collision shapes as python-fcl objects: from URDF collision elements, meshes, boxes and clouds.

Each shape keeps a bounding sphere in its own frame so that collision checks can skip pairs that
are far apart without calling FCL.
"""

from __future__ import annotations

import hashlib
import xml.etree.ElementTree as ET
from dataclasses import dataclass, replace
from pathlib import Path

import fcl
import numpy as np
import trimesh

from foci_core.errors import DataFileError
from foci_core.geometry.se3 import Pose
from foci_core.types import CollisionObject, Mesh


@dataclass
class Shape:
    """One FCL geometry fixed to a parent frame (a robot link, the TCP, or the world)."""

    name: str  # the link / object it belongs to
    local: np.ndarray  # (4, 4) shape frame in the parent frame
    geometry: fcl.CollisionGeometry
    center: np.ndarray  # (3,) bounding-sphere centre in the shape frame
    radius: float
    vertices: np.ndarray  # (V, 3) in the shape frame, for AABBs and the independent check
    faces: np.ndarray | None = None  # (F, 3) for meshes; None for primitives

    def make_object(self) -> fcl.CollisionObject:
        return fcl.CollisionObject(self.geometry, fcl.Transform())


def rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    """URDF roll-pitch-yaw (fixed axes x, y, z) to a rotation matrix."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def box_vertices(half: np.ndarray) -> np.ndarray:
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    return signs * np.asarray(half, dtype=np.float64)


def convex_geometry(vertices: np.ndarray) -> tuple[fcl.Convex, np.ndarray, np.ndarray]:
    """FCL convex of the hull of `vertices`; returns (geometry, hull vertices, hull faces)."""
    hull = trimesh.Trimesh(vertices=np.asarray(vertices, dtype=np.float64)).convex_hull
    v = np.asarray(hull.vertices, dtype=np.float64)
    f = np.asarray(hull.faces, dtype=np.int64)
    flat = np.hstack([np.full((len(f), 1), 3), f]).ravel()
    return fcl.Convex(v, len(f), flat), v, f


def mesh_geometry(vertices: np.ndarray, faces: np.ndarray) -> fcl.BVHModel:
    bvh = fcl.BVHModel()
    bvh.beginModel(len(vertices), len(faces))
    bvh.addSubModel(np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64))
    bvh.endModel()
    return bvh


def _sphere(vertices: np.ndarray) -> tuple[np.ndarray, float]:
    center = 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
    return center, float(np.linalg.norm(vertices - center, axis=1).max())


def box_shape(name: str, half_extents: np.ndarray, local: np.ndarray | None = None) -> Shape:
    half = np.asarray(half_extents, dtype=np.float64)
    v = box_vertices(half)
    c, r = _sphere(v)
    return Shape(name, np.eye(4) if local is None else local, fcl.Box(*(2 * half)), c, r, v)


def hull_shape(name: str, vertices: np.ndarray, local: np.ndarray | None = None) -> Shape:
    geom, v, f = convex_geometry(vertices)
    c, r = _sphere(v)
    return Shape(name, np.eye(4) if local is None else local, geom, c, r, v, f)


def _inflation_directions() -> np.ndarray:
    """26 unit vectors (to the faces, edges and corners of a cube)."""
    d = np.array(
        [[x, y, z] for x in (-1, 0, 1) for y in (-1, 0, 1) for z in (-1, 0, 1) if (x, y, z) != (0, 0, 0)],
        dtype=np.float64,
    )
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def padded_shape(shape: Shape, padding: float) -> Shape:
    """The hull of `shape` grown by about `padding` metres in every direction (a polytope
    approximation of its Minkowski sum with a sphere; at least 0.89 * padding everywhere)."""
    if padding <= 0:
        return shape
    grown = (shape.vertices[:, None, :] + padding * _inflation_directions()[None]).reshape(-1, 3)
    return hull_shape(shape.name, grown, shape.local)


def trimesh_shape(name: str, mesh: Mesh, local: np.ndarray | None = None) -> Shape:
    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int64)
    c, r = _sphere(v)
    return Shape(name, np.eye(4) if local is None else local, mesh_geometry(v, f), c, r, v, f)


def obstacle_shape(obj: CollisionObject, mesh_mode: str = "mesh") -> Shape:
    """A scene obstacle as a Shape whose `local` is its world pose.

    mesh_mode "mesh" keeps the exact triangle mesh (holes stay open); "convex" uses its hull.
    """
    pose = obj.pose.matrix
    if obj.box_half_extents is not None:
        return box_shape(obj.name, obj.box_half_extents, pose)
    if obj.mesh is None or len(obj.mesh.vertices) == 0:
        raise DataFileError(f"collision object {obj.name!r} has neither a mesh nor box extents")
    v = np.ascontiguousarray(obj.mesh.vertices, dtype=np.float64)
    f = np.ascontiguousarray(obj.mesh.faces, dtype=np.int64)
    key = (mesh_mode, hashlib.sha1(v.tobytes() + f.tobytes()).hexdigest())
    cached = _MESH_CACHE.get(key)
    if cached is None:
        if mesh_mode == "convex" or _is_convex(obj.mesh):
            # a convex solid is checked as one (volumetric, and GJK is fast); a triangle BVH is
            # only a surface, so a shape wholly inside it would not count as colliding
            cached = hull_shape(obj.name, v)
        else:
            cached = trimesh_shape(obj.name, obj.mesh)
        if len(_MESH_CACHE) >= 128:  # scenes repeat their meshes every query; bound the memory
            _MESH_CACHE.pop(next(iter(_MESH_CACHE)))
        _MESH_CACHE[key] = cached
    return replace(cached, name=obj.name, local=pose)


_MESH_CACHE: dict[tuple[str, str], Shape] = {}


def _is_convex(mesh: Mesh) -> bool:
    tm = trimesh.Trimesh(vertices=np.asarray(mesh.vertices), faces=np.asarray(mesh.faces), process=True)
    return bool(tm.is_watertight and tm.is_convex)


def object_from_point_cloud(name: str, points: np.ndarray, mode: str = "convex-hull") -> CollisionObject:
    """An obstacle from an estimated (N, 3) world-frame cloud: its convex hull or its world AABB."""
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 4:
        raise DataFileError(f"point cloud of {name!r} must be (N >= 4, 3), got shape {pts.shape}")
    if mode == "box":
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        return CollisionObject(
            name, Pose.from_rt(None, 0.5 * (lo + hi)), box_half_extents=np.maximum(0.5 * (hi - lo), 1e-3)
        )
    if mode != "convex-hull":
        raise ValueError(f"point-cloud obstacle mode must be 'convex-hull' or 'box', got {mode!r}")
    hull = trimesh.Trimesh(vertices=pts).convex_hull
    return CollisionObject(name, Pose(), mesh=Mesh(np.asarray(hull.vertices), np.asarray(hull.faces)))


# ----------------------------------------------------------------------------- URDF


def _origin(elem: ET.Element | None) -> np.ndarray:
    m = np.eye(4)
    if elem is not None:
        m[:3, :3] = rpy_matrix(np.array([float(x) for x in elem.get("rpy", "0 0 0").split()]))
        m[:3, 3] = [float(x) for x in elem.get("xyz", "0 0 0").split()]
    return m


def urdf_link_shapes(
    urdf_path: Path, prefer_convex: bool = True, merge_primitives: bool = True
) -> dict[str, list[Shape]]:
    """Collision shapes of each URDF link, in the link frame.

    Meshes become convex hulls (ManiSkill ships `*.convex.stl` beside each collision mesh; the
    hull of the mesh itself is used otherwise): a conservative and fast model. With
    `merge_primitives`, a link made only of boxes (the Panda's fingers) gets one hull of all
    their corners.
    """
    root = ET.parse(urdf_path).getroot()
    out: dict[str, list[Shape]] = {}
    for link in root.findall("link"):
        name = link.get("name")
        shapes: list[Shape] = []
        box_corners: list[np.ndarray] = []
        for col in link.findall("collision"):
            local = _origin(col.find("origin"))
            geom = col.find("geometry")
            if geom is None:
                continue
            mesh_el, box_el = geom.find("mesh"), geom.find("box")
            if mesh_el is not None:
                path = urdf_path.parent / mesh_el.get("filename")
                convex_path = path.with_name(path.name + ".convex.stl")
                src = convex_path if prefer_convex and convex_path.is_file() else path
                loaded = trimesh.load(src, force="mesh")
                scale = np.array([float(s) for s in mesh_el.get("scale", "1 1 1").split()])
                shapes.append(hull_shape(name, np.asarray(loaded.vertices) * scale, local))
            elif box_el is not None:
                half = 0.5 * np.array([float(s) for s in box_el.get("size").split()])
                if merge_primitives:
                    box_corners.append((local[:3, :3] @ box_vertices(half).T).T + local[:3, 3])
                else:
                    shapes.append(box_shape(name, half, local))
            else:
                raise DataFileError(
                    f"{urdf_path}: link {name!r} has a collision geometry other than "
                    "mesh or box, which the planner does not read"
                )
        if box_corners:
            shapes.append(hull_shape(name, np.vstack(box_corners)))
        if shapes:
            out[name] = shapes
    return out


def urdf_adjacent_pairs(urdf_path: Path, with_geometry: set[str]) -> set[frozenset[str]]:
    """Pairs of links joined by a joint (through links without collision geometry): their hulls
    meet at the joint by construction. An SRDF usually lists them; Fetch's does not."""
    root = ET.parse(urdf_path).getroot()
    parent = {j.find("child").get("link"): j.find("parent").get("link") for j in root.findall("joint")}
    pairs = set()
    for link in with_geometry:
        up = parent.get(link)
        while up is not None and up not in with_geometry:
            up = parent.get(up)
        if up is not None:
            pairs.add(frozenset((link, up)))
    return pairs


def srdf_disabled_pairs(srdf_path: Path | None) -> set[frozenset[str]]:
    if srdf_path is None or not Path(srdf_path).is_file():
        return set()
    root = ET.parse(srdf_path).getroot()
    return {frozenset((d.get("link1"), d.get("link2"))) for d in root.findall("disable_collisions")}
