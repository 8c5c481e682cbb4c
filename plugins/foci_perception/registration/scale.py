"""A model's scale fitted to the camera's points: for objects the user scanned at another size
than they are now (the `object_scale` perturbation with the shipped models).

The model is registered at its given size (the rigid `register`), then tried at each scale of a
grid (2 %, then 0.4 % about the best), posed by a short ICP at that scale and scored by its
silhouette against the observed one (`ScaleFit`). An ICP that fits the scale as a free
parameter (Umeyama's similarity) hardly moves it, and a cost of point distances both ways
shrinks the model where the camera samples its faces sparsely.
The model is scaled about its own origin, so a functional frame found
geometrically (a hole's centre, an end) stays at that origin: the pose the fit gives is the
scaled object's functional frame. A last rigid registration of the scaled model scores it (the
estimator's usual confidence).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from foci_core.types import Mesh

from .visibility import View

_COARSE_STEP, _FINE_STEP = 0.02, 0.004  # the scale grids
_ICP_STEPS = 6  # rigid ICP steps at each scale
_REACH = 3.0  # voxels: farther matches count as this far (and move nothing)
_MIN_MATCHES = 10


def scaled_mesh(mesh: Mesh, scale: float) -> Mesh:
    """`mesh` scaled by `scale` about its own origin (colours kept)."""
    return Mesh(np.asarray(mesh.vertices, float) * float(scale), mesh.faces, vertex_colors=mesh.vertex_colors)


class ScaleFit:
    """The observed points against the model at one scale after another (`fit`).

    At each scale a rigid ICP (observed points to the nearest points of the model's surface,
    `closest`, in the unscaled model's frame) poses the model from the registered pose; the
    scale is then scored by the model's silhouette against the observed one: the model's
    surface is ray cast through the camera's pixels about the observed ones, and the cost is
    the pixels in one silhouette and not the other, over the observed pixels. Faces alone fix
    only where they lie, which a larger model with the same corner fits as well; where they end
    pins the scale. Pixels where something observed stands in front of the model (`view`'s
    occluders), and the foot that the table's band cuts off the observed points, are not counted.
    """

    def __init__(
        self,
        points: np.ndarray,
        closest: Callable[[np.ndarray], np.ndarray],
        raycaster,
        view: View,
        voxel: float,
    ):
        self.points, self.closest, self.raycaster, self.view, self.voxel = points, closest, raycaster, view, voxel
        self.lowest = float(points[:, 2].min()) + voxel  # the foot is cut with the table below this
        camera = view.camera
        inside, index, _ = view.project(points)
        rows, cols = np.divmod(index[inside], camera.width)
        height, width = rows.max() - rows.min() + 1, cols.max() - cols.min() + 1
        r0, c0 = (
            max(0, rows.min() - height // 2),
            max(0, cols.min() - width // 2),
        )  # room for a model half as large again
        r1, c1 = min(camera.height, rows.max() + height // 2 + 1), min(camera.width, cols.max() + width // 2 + 1)
        grid_r, grid_c = np.mgrid[r0:r1, c0:c1]
        self.pixels = (grid_r * camera.width + grid_c).ravel()
        self.seen = np.isin(self.pixels, index[inside])
        rays = np.stack([grid_c.ravel() + 0.5, grid_r.ravel() + 0.5, np.ones(grid_r.size)], axis=1)
        local = rays @ np.linalg.inv(camera.intrinsics).T  # camera frame, z = 1: the ray's length is its depth
        self.directions = local @ camera.extrinsics.matrix[:3, :3].T
        self.eye = camera.extrinsics.translation

    def at(self, scale: float, transform: np.ndarray) -> tuple[float, np.ndarray]:
        """(cost, refined 4x4 world-from-model pose) of the model at `scale`."""
        rotation, translation = transform[:3, :3].copy(), transform[:3, 3].copy()
        reach = _REACH * self.voxel
        for _ in range(_ICP_STEPS):
            local = (self.points - translation) @ rotation / scale
            on_model = self.closest(local)
            near = np.linalg.norm(local - on_model, axis=1) * scale < reach
            if near.sum() < _MIN_MATCHES:
                break
            rotation, translation = _rigid_at(on_model[near] * scale, self.points[near])
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = rotation, translation
        return self.silhouette_cost(scale, pose), pose

    def silhouette_cost(self, scale: float, pose: np.ndarray) -> float:
        import open3d as o3d

        rotation, translation = pose[:3, :3], pose[:3, 3]
        origin = (self.eye - translation) @ rotation / scale
        directions = self.directions @ rotation / scale
        rays = np.hstack([np.broadcast_to(origin, directions.shape), directions]).astype(np.float32)
        depth = self.raycaster.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy().astype(np.float64)
        model = np.isfinite(depth)
        hit_z = self.eye[2] + np.where(model, depth, 0.0) * self.directions[:, 2]
        hidden = self.view.occluder_depth[self.pixels] < depth - self.view.tolerance
        counted = model & ~hidden & (hit_z > self.lowest)
        extra = np.count_nonzero(counted & ~self.seen)
        missing = np.count_nonzero(self.seen & ~model)
        return (extra + missing) / max(1, np.count_nonzero(self.seen))

    def fit(self, transform: np.ndarray, scale_range: tuple[float, float]) -> tuple[float, np.ndarray]:
        """(scale, pose) of least cost: a grid over `scale_range`, then a finer one about its best."""
        lo, hi = scale_range
        best = (np.inf, 1.0, transform)
        for step, span in ((_COARSE_STEP, None), (_FINE_STEP, _COARSE_STEP)):
            centre = best[1]
            grid = np.arange(lo, hi + 1e-9, step) if span is None else centre + np.arange(-span, span + 1e-9, step)
            for scale in grid[(grid >= lo) & (grid <= hi)]:
                cost, pose = self.at(float(scale), transform if span is None else best[2])
                if cost < best[0]:
                    best = (cost, float(scale), pose)
        return best[1], best[2]


def _rigid_at(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) minimising sum |target - (R source + t)|^2 (Kabsch)."""
    mu_s, mu_t = source.mean(axis=0), target.mean(axis=0)
    u, _, vt = np.linalg.svd((target - mu_t).T @ (source - mu_s))
    rotation = u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt)) or 1.0]) @ vt
    return rotation, mu_t - rotation @ mu_s
