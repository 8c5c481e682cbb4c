"""Single-view partial point clouds ray-cast from meshes, for testing and benchmarking estimators
without a simulator.

A pinhole camera (OpenCV convention, like `foci_core.types.CameraInfo`) looks at objects resting on
a table; rays are cast against every mesh and the table, so each object's cloud holds only the
points the camera would see (self-occlusion, occlusion by other objects, the table hiding the
bottom face), plus Gaussian noise along the depth axis. The shapes mirror the ManiSkill task objects
(cube, peg, L-shaped tool, charger, box with a hole) at their real sizes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from foci_core.errors import FociError
from foci_core.geometry.se3 import Pose
from foci_core.types import CameraInfo, Mesh, Observation


def _box(half: tuple[float, float, float], centre: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> Mesh:
    hx, hy, hz = half
    corners = np.array([[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    corners += np.asarray(centre)
    # Outward-facing triangles of the 6 faces; corner index = 4*ix + 2*iy + iz.
    faces = np.array(
        [
            [0, 1, 3],
            [0, 3, 2],
            [4, 6, 7],
            [4, 7, 5],  # x-, x+
            [0, 4, 5],
            [0, 5, 1],
            [2, 3, 7],
            [2, 7, 6],  # y-, y+
            [0, 2, 6],
            [0, 6, 4],
            [1, 5, 7],
            [1, 7, 3],  # z-, z+
        ]
    )
    return Mesh(corners, faces)


def merge_meshes(parts: list[Mesh]) -> Mesh:
    vertices, faces, offset = [], [], 0
    for part in parts:
        vertices.append(part.vertices)
        faces.append(part.faces + offset)
        offset += len(part.vertices)
    return Mesh(np.concatenate(vertices), np.concatenate(faces))


@dataclass(frozen=True)
class SyntheticObject:
    name: str
    mesh: Mesh
    symmetry: str
    rest_height: float  # z of the frame origin when the object rests on the table


def cube(half: float = 0.02) -> SyntheticObject:
    return SyntheticObject("cube", _box((half, half, half)), "cube", half)


def peg(half_length: float = 0.1, radius: float = 0.02) -> SyntheticObject:
    """PegInsertionSide's peg: a square-section bar along x (head and tail differ only in colour)."""
    return SyntheticObject("peg", _box((half_length, radius, radius)), "square-prism-x", radius)


def l_tool(handle: float = 0.2, hook: float = 0.05, width: float = 0.02, height: float = 0.02) -> SyntheticObject:
    """PullCubeTool's L-shaped tool: a handle along x and a hook along y at its far end."""
    parts = [
        _box((handle / 2, width / 2, height / 2), (handle / 2, 0.0, 0.0)),
        _box((width / 2, hook / 2, height / 2), (handle - width / 2, hook / 2 + width / 2, 0.0)),
    ]
    return SyntheticObject("l-tool", merge_meshes(parts), "none", height / 2)


def charger() -> SyntheticObject:
    """PlugCharger's charger: a base with two thin prongs along +x (a half turn about x maps it
    onto itself)."""
    base, prong, gap = (0.02, 0.015, 0.012), (0.008, 0.00075, 0.0032), 0.006
    parts = [
        _box(base, (-base[0], 0.0, 0.0)),
        _box(prong, (prong[0], gap, 0.0)),
        _box(prong, (prong[0], -gap, 0.0)),
    ]
    return SyntheticObject("charger", merge_meshes(parts), "flip-x", base[2])


def holed_box(
    half_length: float = 0.1, inner: float = 0.023, outer: float = 0.1, centre: tuple[float, float] = (0.02, -0.015)
) -> SyntheticObject:
    """PegInsertionSide's box: four slabs around an off-centre square hole along x (no symmetry)."""
    cy, cz = centre
    parts = [
        _box((half_length, (outer - (cy + inner)) / 2, outer), (0.0, (outer + cy + inner) / 2, 0.0)),
        _box((half_length, (outer + (cy - inner)) / 2, outer), (0.0, (cy - inner - outer) / 2, 0.0)),
        _box((half_length, inner, (outer - (cz + inner)) / 2), (0.0, cy, (outer + cz + inner) / 2)),
        _box((half_length, inner, (outer + (cz - inner)) / 2), (0.0, cy, (cz - inner - outer) / 2)),
    ]
    return SyntheticObject("holed-box", merge_meshes(parts), "none", outer)


SHAPES = {"cube": cube, "peg": peg, "l-tool": l_tool, "charger": charger, "holed-box": holed_box}


def shape(name: str) -> SyntheticObject:
    try:
        return SHAPES[name]()
    except KeyError:
        raise FociError(f"unknown synthetic shape {name!r}; accepted: {', '.join(SHAPES)}") from None


def look_at_camera(eye, target, width: int = 256, height: int = 256, fov: float = np.pi / 3) -> CameraInfo:
    """A pinhole camera at `eye` looking at `target` (world z up), OpenCV axes, vertical fov (rad)."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    if np.linalg.norm(x) < 1e-6:
        x = np.array([1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    f = 0.5 * height / np.tan(fov / 2)
    intrinsics = np.array([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1]])
    return CameraInfo(intrinsics, Pose.from_rt(np.stack([x, y, z], axis=1), eye), width, height)


def render_clouds(
    objects: dict[str, tuple[Mesh, Pose]],
    camera: CameraInfo,
    depth_noise: float = 0.0,
    rng: np.random.Generator | None = None,
    table_height: float | None = 0.0,
) -> dict[str, np.ndarray]:
    """World-frame points seen by `camera` on each object (ray casting, with occlusion).

    `depth_noise` is the standard deviation (m) of Gaussian noise along the camera's z axis.
    """
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    ids = {}
    for name, (mesh, pose) in objects.items():
        verts = pose.apply(mesh.vertices).astype(np.float32)
        ids[scene.add_triangles(verts, mesh.faces.astype(np.uint32))] = name
    if table_height is not None:
        table = _box((2.0, 2.0, 0.01), (0.0, 0.0, table_height - 0.01))
        scene.add_triangles(table.vertices.astype(np.float32), table.faces.astype(np.uint32))
    world_to_cam = camera.extrinsics.inv().matrix
    rays = scene.create_rays_pinhole(
        o3d.core.Tensor(camera.intrinsics), o3d.core.Tensor(world_to_cam), camera.width, camera.height
    )
    hit = scene.cast_rays(rays)
    t_hit = hit["t_hit"].numpy().reshape(-1)
    geom = hit["geometry_ids"].numpy().reshape(-1)
    rays_np = rays.numpy().reshape(-1, 6)
    points = rays_np[:, :3] + t_hit[:, None] * rays_np[:, 3:]
    if depth_noise > 0:
        if rng is None:
            raise ValueError("depth noise needs a numpy Generator")
        cam_points = camera.extrinsics.inv().apply(points[np.isfinite(t_hit)])
        cam_points *= (1.0 + rng.normal(0.0, depth_noise, len(cam_points)) / cam_points[:, 2])[:, None]
        points[np.isfinite(t_hit)] = camera.extrinsics.apply(cam_points)
    return {name: points[(geom == gid) & np.isfinite(t_hit)] for gid, name in ids.items()}


def random_resting_pose(
    obj: SyntheticObject, rng: np.random.Generator, xy_range: float = 0.1, yaw_only: bool = True
) -> Pose:
    """A pose on the table: random x, y within +-xy_range, random yaw (or any rotation)."""
    xy = rng.uniform(-xy_range, xy_range, 2)
    if yaw_only:
        rot = Pose.from_axis_angle(np.array([0.0, 0.0, rng.uniform(-np.pi, np.pi)])).rotation
        return Pose.from_rt(rot, [xy[0], xy[1], obj.rest_height])
    q = rng.normal(size=4)
    rot = Pose.from_pos_quat(np.zeros(3), q / np.linalg.norm(q), "wxyz").rotation
    radius = float(np.max(np.linalg.norm(obj.mesh.vertices, axis=1)))
    return Pose.from_rt(rot, [xy[0], xy[1], radius + 0.01])


def synthetic_observation(
    objects: dict[str, tuple[Mesh, Pose]], camera: CameraInfo, depth_noise: float, rng: np.random.Generator
) -> Observation:
    """An Observation as a simulator would give it: clouds, camera, privileged poses."""
    clouds = render_clouds(objects, camera, depth_noise, rng)
    return Observation(
        step=0,
        clouds=clouds,
        camera=camera,
        tcp_pose=Pose(),
        gripper_closed=False,
        qpos=np.zeros(7),
        object_poses={n: p for n, (_, p) in objects.items()},
    )
