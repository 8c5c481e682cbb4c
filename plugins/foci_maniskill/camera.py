"""The fixed front RGB-D camera (its raw world cloud with colour, and the renderer's segmentation
of it into per-object clouds, privileged), and the render camera of episode videos."""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import sapien

from foci_core.geometry.se3 import Pose
from foci_core.parts.privileged import GuardedSegmentation
from foci_core.types import CameraFrame, CameraInfo

from .config import CameraConfig, PerturbationConfig, VideoConfig

# Columns: the OpenCV camera axes (x right, y down, z forward) in SAPIEN's camera frame
# (x forward, y left, z up).
_CV_IN_SAPIEN = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """4x4 world pose of a SAPIEN camera at `eye` looking at `target`, world z kept up."""
    forward = np.asarray(target, float) - np.asarray(eye, float)
    forward /= np.linalg.norm(forward)
    left = np.cross([0.0, 0.0, 1.0], forward)
    if np.linalg.norm(left) < 1e-6:  # looking straight down: any horizontal left axis will do
        left = np.array([0.0, 1.0, 0.0])
    left /= np.linalg.norm(left)
    up = np.cross(forward, left)
    m = np.eye(4)
    m[:3, :3] = np.stack([forward, left, up], axis=1)
    m[:3, 3] = eye
    return m


_SHADER = os.path.join(os.path.dirname(sapien.__file__), "vulkan_shader", "minimal")
_KEEPERS: dict[tuple[str, str], tuple] = {}


def keep_shader_compiled(scene: sapien.Scene, shader: str = _SHADER) -> None:
    """SAPIEN frees a shader's compiled pipelines when the last camera using it goes, as it does
    whenever a task switch closes the env (and with it the scene and its cameras); SwiftShader
    then compiles them again at the next picture, half a minute or more. A 16x16 camera on the
    same device, in a scene of its own kept for the process, holds them: a task switch then
    costs a second."""
    device = scene.render_system.device
    key = (str(device), shader)
    if key in _KEEPERS:
        return
    keeper = sapien.Scene([sapien.physx.PhysxCpuSystem(), sapien.render.RenderSystem(device)])
    camera = sapien.render.RenderCameraComponent(16, 16, shader)
    entity = sapien.Entity()
    entity.add_component(camera)
    keeper.add_entity(entity)
    keeper.update_render()
    camera.take_picture()
    _KEEPERS[key] = (keeper, camera)


def _euler_xyz(deg: tuple[float, float, float]) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler("xyz", deg, degrees=True).as_matrix()


@dataclass
class Capture:
    clouds: dict[str, np.ndarray]
    image: np.ndarray | None
    colors: dict[str, np.ndarray] | None
    scene: np.ndarray | None
    robot: np.ndarray | None = None
    frame: CameraFrame | None = None  # every valid pixel, with the segmentation behind the guard


class FrontCamera:
    """One camera added to a SAPIEN scene; `capture` returns clouds keyed by object name."""

    def __init__(self, scene: sapien.Scene, config: CameraConfig, perturb: PerturbationConfig):
        self.config = config
        pose = look_at(np.add(config.eye, perturb.camera_position_offset), config.target)
        pose[:3, :3] = pose[:3, :3] @ _euler_xyz(perturb.camera_rotation_offset_deg)
        self.pose_sapien = pose
        keep_shader_compiled(scene)
        self.component = sapien.render.RenderCameraComponent(config.width, config.height, _SHADER)
        self.component.set_fovy(np.deg2rad(config.fov_deg), compute_x=True)
        self.component.near = config.near
        self.component.far = config.far
        self.entity = sapien.Entity()
        self.entity.name = "foci_front_camera"
        self.entity.add_component(self.component)
        self.entity.set_pose(sapien.Pose(pose))
        scene.add_entity(self.entity)
        self.scene = scene

    def info(self) -> CameraInfo:
        extr = self.pose_sapien.copy()
        extr[:3, :3] = extr[:3, :3] @ _CV_IN_SAPIEN
        return CameraInfo(
            intrinsics=np.asarray(self.component.get_intrinsic_matrix(), float),
            extrinsics=Pose(extr),
            width=self.config.width,
            height=self.config.height,
        )

    def capture(
        self,
        ids_by_name: dict[str, list[int]],
        rng: np.random.Generator,
        with_rgb: bool = False,
        not_scene_ids: list[int] | None = None,
        robot_ids: list[int] | None = None,
    ) -> Capture:
        """Per-object world clouds (and colours, row by row with them, when the config's `colors`
        is on), the RGB image when `with_rgb`, when `not_scene_ids` is given the scene cloud
        (every other valid point whose render id is not among those ids nor the objects'), and
        when `robot_ids` is given the points on those (the robot's own links). The raw frame
        (every valid pixel's world point and colour) carries the same cut as indices into it:
        a grounding reading the segmentation gets these clouds exactly."""
        self.scene.update_render()
        self.component.take_picture()
        ps = np.asarray(self.component.get_picture("PositionSegmentation"))
        # The minimal shader gives camera-frame (OpenGL axes) positions in millimetres.
        pos = ps[..., :3].astype(np.float64) / 1000.0
        seg = ps[..., 3].astype(np.int64)
        valid = pos[..., 2] < 0.0
        if self.config.depth_noise_std > 0:
            depth = -pos[..., 2:3]
            noisy = depth + rng.normal(0.0, self.config.depth_noise_std, depth.shape)
            pos = pos * np.where(depth > 0, noisy / np.maximum(depth, 1e-9), 1.0)
        # The colour picture comes from the same render pass: reading it costs a copy, no render.
        image = self._color_image() if (with_rgb or self.config.colors) else None
        model = np.asarray(self.component.get_model_matrix(), float)
        index = np.full(valid.shape, -1, np.int64)  # pixel -> its row in the frame's points
        index[valid] = np.arange(int(valid.sum()))
        clouds: dict[str, np.ndarray] = {}
        colors: dict[str, np.ndarray] | None = {} if self.config.colors else None
        cut: dict[str, np.ndarray] = {}
        for name, ids in ids_by_name.items():
            mask = valid & np.isin(seg, ids)
            pts = pos[mask]
            if len(pts) < self.config.min_points:
                clouds[name] = np.zeros((0, 3))
                cut[name] = np.zeros(0, np.int64)
                if colors is not None:
                    colors[name] = np.zeros((0, 3), np.uint8)
                continue
            clouds[name] = pts @ model[:3, :3].T + model[:3, 3]
            cut[name] = index[mask]
            if colors is not None:
                colors[name] = image[mask]  # same mask, same row order as the points
        scene = scene_cut = None
        if not_scene_ids is not None:
            taken = [i for ids in ids_by_name.values() for i in ids] + list(not_scene_ids)
            in_scene = valid & ~np.isin(seg, taken)
            scene, scene_cut = pos[in_scene] @ model[:3, :3].T + model[:3, 3], index[in_scene]
        robot = robot_cut = None
        if robot_ids is not None:
            on_robot = valid & np.isin(seg, robot_ids)
            robot, robot_cut = pos[on_robot] @ model[:3, :3].T + model[:3, 3], index[on_robot]
        rows, cols = np.nonzero(valid)  # row by row, as boolean indexing orders the points
        frame = CameraFrame(
            points=pos[valid] @ model[:3, :3].T + model[:3, 3],
            colors=image[valid] if colors is not None else None,
            pixels=np.stack([rows, cols], axis=1).astype(np.int32),
            info=self.info(),
            segmentation=GuardedSegmentation(cut, robot_cut, scene_cut),
        )
        return Capture(clouds, image if with_rgb else None, colors, scene, robot, frame)

    def _color_image(self) -> np.ndarray:
        color = np.asarray(self.component.get_picture("Color"))[..., :3]
        return np.clip(color * 255.0 if color.dtype != np.uint8 else color, 0, 255).astype(np.uint8)


class VideoCamera:
    """A colour-only camera for episode videos, added to a SAPIEN scene."""

    def __init__(self, scene: sapien.Scene, config: VideoConfig):
        keep_shader_compiled(scene)
        self.component = sapien.render.RenderCameraComponent(config.width, config.height, _SHADER)
        self.component.set_fovy(np.deg2rad(config.fov_deg), compute_x=True)
        self.entity = sapien.Entity()
        self.entity.name = "foci_video_camera"
        self.entity.add_component(self.component)
        self.entity.set_pose(sapien.Pose(look_at(np.asarray(config.eye), np.asarray(config.target))))
        scene.add_entity(self.entity)
        self.scene = scene

    def frame(self) -> np.ndarray:
        """(H, W, 3) uint8 RGB of the scene now."""
        self.scene.update_render()
        self.component.take_picture()
        color = np.asarray(self.component.get_picture("Color"))[..., :3]
        return np.clip(color * 255.0 if color.dtype != np.uint8 else color, 0, 255).astype(np.uint8)


def _linear_to_srgb8(linear: np.ndarray) -> np.ndarray:
    """Linear-light RGB in [0, 1] -> 8-bit sRGB (how the Color picture encodes a material's base
    colour, up to the shading's brightness)."""
    c = np.clip(np.asarray(linear, float), 0.0, 1.0)
    srgb = np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1 / 2.4) - 0.055)
    return np.round(srgb * 255.0).astype(np.uint8)


def render_body_colors(
    entity: sapien.Entity, points: np.ndarray, look=None, samples_per_shape: int = 2000
) -> np.ndarray | None:
    """(N, 3) uint8 sRGB colour of each of `points` (entity frame, e.g. collision-mesh vertices):
    the base colour of the nearest visual shape of the entity's render body. None when the body
    has no shapes or any of its materials is textured (its colour then varies over the surface).
    `look(material)` gives a material's (base colour, texture); default: as it is now."""
    look = look or (lambda material: (material.base_color, material.base_color_texture))
    import trimesh
    from mani_skill.utils.geometry.trimesh_utils import get_render_shape_meshes
    from scipy.spatial import cKDTree

    body = entity.find_component_by_type(sapien.render.RenderBodyComponent)
    if body is None:
        return None
    surfaces, colors = [], []
    rng = np.random.default_rng(0)  # fixed: the same object always gets the same colours
    for shape in body.render_shapes:
        meshes = get_render_shape_meshes(shape)  # entity frame, one per part of a triangle mesh
        materials = (
            [p.material for p in shape.parts]
            if isinstance(shape, sapien.render.RenderShapeTriangleMesh)
            else [shape.material] * len(meshes)
        )
        for mesh, material in zip(meshes, materials):
            base_color, texture = look(material)
            if texture is not None:
                return None
            # Vertices and surface samples both: a collision vertex on a visual corner or face
            # then finds its own shape at (near) zero distance.
            dense, _ = trimesh.sample.sample_surface(mesh, samples_per_shape, seed=rng)
            pts = np.vstack([np.asarray(mesh.vertices, float), np.asarray(dense, float)])
            surfaces.append(pts)
            colors.append(np.repeat(_linear_to_srgb8(base_color[:3])[None], len(pts), axis=0))
    if not surfaces:
        return None
    _, nearest = cKDTree(np.vstack(surfaces)).query(np.asarray(points, float), k=1)
    return np.vstack(colors)[nearest]
