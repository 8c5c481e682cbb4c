"""The fixed front RGB-D camera: renders depth + segmentation and cuts per-object world clouds."""

from __future__ import annotations

import os

import numpy as np
import sapien

from foci_core.se3 import Pose
from foci_core.types import CameraInfo

from .config import CameraConfig, PerturbationConfig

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


def _euler_xyz(deg: tuple[float, float, float]) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler("xyz", deg, degrees=True).as_matrix()


class FrontCamera:
    """One camera added to a SAPIEN scene; `capture` returns clouds keyed by object name."""

    def __init__(self, scene: sapien.Scene, config: CameraConfig, perturb: PerturbationConfig):
        self.config = config
        pose = look_at(np.add(config.eye, perturb.camera_position_offset), config.target)
        pose[:3, :3] = pose[:3, :3] @ _euler_xyz(perturb.camera_rotation_offset_deg)
        self.pose_sapien = pose
        shader = os.path.join(os.path.dirname(sapien.__file__), "vulkan_shader", "minimal")
        self.component = sapien.render.RenderCameraComponent(config.width, config.height, shader)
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
        return CameraInfo(intrinsics=np.asarray(self.component.get_intrinsic_matrix(), float),
                          extrinsics=Pose(extr), width=self.config.width, height=self.config.height)

    def capture(self, ids_by_name: dict[str, list[int]], rng: np.random.Generator,
                with_rgb: bool = False) -> tuple[dict[str, np.ndarray], np.ndarray | None]:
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
        model = np.asarray(self.component.get_model_matrix(), float)
        clouds: dict[str, np.ndarray] = {}
        for name, ids in ids_by_name.items():
            mask = valid & np.isin(seg, ids)
            pts = pos[mask]
            if len(pts) < self.config.min_points:
                clouds[name] = np.zeros((0, 3))
                continue
            clouds[name] = pts @ model[:3, :3].T + model[:3, 3]
        rgb = None
        if with_rgb:
            color = np.asarray(self.component.get_picture("Color"))[..., :3]
            rgb = np.clip(color * 255.0 if color.dtype != np.uint8 else color, 0, 255).astype(np.uint8)
        return clouds, rgb
