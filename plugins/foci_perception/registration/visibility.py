"""What the camera could see: which pixels it has, what other observed objects hide, and where
rays from it first meet a mesh (for the coverage and violation scores)."""

from __future__ import annotations

import numpy as np

from foci_core.types import CameraInfo

from .levels import require_open3d


class View:
    """The camera that took the cloud: where it is and, when its intrinsics are known, which
    pixels it has and what other observed objects and the robot's own links (`robot`) hide in
    each (so that surface outside the image or behind another object is not expected to be seen)."""

    def __init__(
        self,
        position: np.ndarray,
        camera: CameraInfo | None = None,
        occluders: np.ndarray | None = None,
        tolerance: float = 0.005,
        robot: np.ndarray | None = None,
    ):
        self.position = np.asarray(position, dtype=np.float64)
        self.camera, self.tolerance = camera, tolerance
        self.occluder_depth = self.scene_depth = None
        self.hides_robot = camera is not None and robot is not None and len(robot) > 0
        if camera is not None:
            self.scene_depth = self._depth_map(occluders)
            self.occluder_depth = (
                self.scene_depth
                if robot is None or not len(robot)
                else np.minimum(self.scene_depth, self._depth_map(robot))
            )

    def _depth_map(self, points: np.ndarray | None) -> np.ndarray:
        """Per pixel, the depth of the nearest of `points` (inf where none)."""
        depth_map = np.full(self.camera.width * self.camera.height, np.inf)
        if points is not None and len(points):
            inside, index, depth = self.project(points)
            np.minimum.at(depth_map, index[inside], depth[inside])
        return depth_map

    def project(self, world: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(inside the image, flat pixel index, depth along the optical axis) of world points."""
        cam = self.camera
        local = cam.extrinsics.inv().apply(world)
        depth = local[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = (local @ cam.intrinsics.T)[:, :2] / depth[:, None]
        inside = (depth > 0) & np.all(np.isfinite(uv), axis=1)
        u = np.where(inside, np.floor(uv[:, 0]), -1).astype(np.int64)
        v = np.where(inside, np.floor(uv[:, 1]), -1).astype(np.int64)
        inside &= (u >= 0) & (u < cam.width) & (v >= 0) & (v < cam.height)
        return inside, np.where(inside, v * cam.width + u, 0), depth

    def can_see(self, world: np.ndarray, past_robot: bool = False) -> np.ndarray:
        """Which world points fall inside the image and are not behind another observed object
        (nor behind the robot, unless `past_robot`: what the camera would see without the arm)."""
        if self.camera is None:
            return np.ones(len(world), dtype=bool)
        inside, index, depth = self.project(world)
        occluding = self.scene_depth if past_robot else self.occluder_depth
        return inside & (occluding[index] > depth - self.tolerance)


def first_hits(raycaster, origins: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For (K, 3) origins and (K, M, 3) targets: (distance to each target, distance to the first
    mesh surface on the way), both (K, M)."""
    o3d = require_open3d()
    rays = targets - origins[:, None]
    distance = np.linalg.norm(rays, axis=2)
    rays = rays / np.maximum(distance, 1e-12)[..., None]
    packed = np.concatenate([np.broadcast_to(origins[:, None], rays.shape), rays], axis=2)
    hits = raycaster.cast_rays(o3d.core.Tensor(packed.reshape(-1, 6).astype(np.float32)))["t_hit"].numpy()
    return distance, hits.reshape(distance.shape)
