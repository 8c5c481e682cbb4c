"""Model-based 6-DoF pose from a single-view partial cloud: the classical stand-in for the paper's
FoundationPose (which needs network weights that cannot be loaded here).

Pipeline, per object: the mesh surface is sampled once (cached) and both clouds are voxelised at
the same size; FPFH features on both give RANSAC hypotheses (our own seeded RANSAC over feature
matches, so results are reproducible), optionally one from Fast Global Registration, and a fixed
spread of rotations placed at the observed centroid adds hypotheses that do not depend on features
(small objects give few, weak features). Every hypothesis gets a short point-to-plane ICP, is
scored, and the best few are refined (point-to-plane ICP or Generalized ICP) and scored again.

The score multiplies *fitness* (share of observed points lying on the model) by *coverage* (share
of the model's camera-facing surface that was observed): fitness alone cannot tell a small face
slid over a large one from the right pose, coverage can. `confidence` = fitness x coverage.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from foci_core.errors import EnvironmentProblem, FociError, PluginError
from foci_core.interfaces import PoseEstimator
from foci_core.se3 import Pose, quat_to_matrix, rotation_angle
from foci_core.types import GRIPPER, Mesh, Observation, PoseEstimate

from .config import RegistrationConfig
from .pointcloud import sample_surface, voxel_downsample


def _open3d():
    try:
        import open3d as o3d
    except ImportError as exc:
        hint = (" (Debian: apt-get install libusb-1.0-0)" if "libusb" in str(exc)
                else " (pip install 'foci[perception]')")
        raise EnvironmentProblem(f"the registration pose estimator needs open3d, which failed to "
                                 f"import: {exc}{hint}") from exc
    return o3d


def super_fibonacci_rotations(count: int) -> np.ndarray:
    """`count` rotations spread evenly over SO(3) (the super-Fibonacci spiral of Alexa, 2022)."""
    phi, psi = np.sqrt(2.0), 1.533751168755204288118041
    s = np.arange(count) + 0.5
    r, big_r = np.sqrt(s / count), np.sqrt(1.0 - s / count)
    alpha, beta = 2 * np.pi * s / phi, 2 * np.pi * s / psi
    q = np.stack([r * np.sin(alpha), r * np.cos(alpha), big_r * np.sin(beta), big_r * np.cos(beta)], axis=1)
    return quat_to_matrix(q, "wxyz")


def _kabsch(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Batched least-squares rigid transforms (B, 4, 4) taking (B, k, 3) src onto dst."""
    cs, cd = src.mean(axis=1, keepdims=True), dst.mean(axis=1, keepdims=True)
    h = np.einsum("bki,bkj->bij", src - cs, dst - cd)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(np.einsum("bij,bjk->bik", vt.transpose(0, 2, 1), u.transpose(0, 2, 1))))
    fix = np.broadcast_to(np.eye(3), h.shape).copy()
    fix[:, 2, 2] = d
    rot = np.einsum("bji,bjk,blk->bil", vt, fix, u)
    out = np.broadcast_to(np.eye(4), (len(h), 4, 4)).copy()
    out[:, :3, :3] = rot
    out[:, :3, 3] = cd[:, 0] - np.einsum("bij,bj->bi", rot, cs[:, 0])
    return out


@dataclass
class _Level:
    """A voxelised cloud at one resolution, with what the search and the scores need."""

    points: np.ndarray  # (M, 3)
    normals: np.ndarray  # (M, 3), outward for a model, towards the camera for a scene
    tree: cKDTree
    cloud: object  # open3d PointCloud with normals
    voxel: float


@dataclass
class _Model:
    fine: _Level  # object frame
    coarse: _Level  # twice the voxel: the many hypotheses are first sorted out on this one
    raycaster: object  # open3d RaycastingScene of the mesh, object frame
    features: np.ndarray  # (M, 33) FPFH of the fine level
    diameter: float

    @property
    def voxel(self) -> float:
        return self.fine.voxel


def _level(points: np.ndarray, voxel: float, normals: np.ndarray | None = None,
           camera: np.ndarray | None = None) -> _Level:
    """Voxelise; keep the given normals, or estimate them (turned towards `camera` when known)."""
    o3d = _open3d()
    points, normals = voxel_downsample(points, voxel, normals)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    if normals is None:
        cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=3 * voxel, max_nn=30))
        if camera is not None:
            cloud.orient_normals_towards_camera_location(np.asarray(camera, dtype=np.float64))
        normals = np.asarray(cloud.normals).copy()
    else:
        cloud.normals = o3d.utility.Vector3dVector(normals)
    return _Level(points, normals, cKDTree(points), cloud, voxel)


@dataclass
class _Hypothesis:
    transform: np.ndarray  # model_from_world (4, 4)
    origin: str
    score: float = -np.inf
    fitness: float = 0.0
    coverage: float = 0.0
    rmse: float = np.inf
    violation: float = 0.0  # share of observed points behind the posed model's visible surface


def _outer_surface(mesh: Mesh, points: np.ndarray, normals: np.ndarray, diameter: float,
                   views: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """The surface samples some outside viewpoint sees, with normals turned towards it.

    Meshes built from several overlapping parts (a simulator's box primitives) have faces inside
    the solid that no camera can see; left in, they would make every pose look partly unobserved.
    """
    o3d = _open3d()
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(np.asarray(mesh.vertices, dtype=np.float32), np.asarray(mesh.faces, dtype=np.uint32))
    i = np.arange(views) + 0.5
    z = 1 - 2 * i / views
    azimuth = np.pi * (1 + 5 ** 0.5) * i
    directions = np.stack([np.sqrt(1 - z * z) * np.cos(azimuth), np.sqrt(1 - z * z) * np.sin(azimuth), z], axis=1)
    centre = 0.5 * (np.min(mesh.vertices, axis=0) + np.max(mesh.vertices, axis=0))
    seen = np.zeros(len(points), dtype=bool)
    facing_sign = np.zeros(len(points))
    tolerance = 1e-4 + 1e-3 * diameter
    for direction in directions:
        eye = centre + 2.0 * diameter * direction
        rays = points - eye
        distance = np.linalg.norm(rays, axis=1)
        rays /= distance[:, None]
        hit = scene.cast_rays(o3d.core.Tensor(np.hstack([np.broadcast_to(eye, points.shape), rays]).astype(np.float32)))
        first = hit["t_hit"].numpy()
        visible = first >= distance - tolerance
        seen |= visible
        # The side a viewpoint sees a face from is its outside.
        facing_sign[visible] += np.sign(np.einsum("ij,ij->i", normals[visible], -rays[visible]))
    keep = seen if seen.sum() >= 0.05 * len(points) else np.ones(len(points), dtype=bool)
    normals = np.where((facing_sign < 0)[:, None], -normals, normals)
    return points[keep], normals[keep]


def _first_hits(raycaster, origin: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(distance to each target, distance to the first mesh surface on the way) from `origin`."""
    o3d = _open3d()
    rays = targets - origin
    distance = np.linalg.norm(rays, axis=1)
    rays /= np.maximum(distance, 1e-12)[:, None]
    packed = np.hstack([np.broadcast_to(origin, targets.shape), rays]).astype(np.float32)
    return distance, raycaster.cast_rays(o3d.core.Tensor(packed))["t_hit"].numpy()


class RegistrationEstimator(PoseEstimator):
    """Mesh-to-partial-cloud registration: FPFH + RANSAC hypotheses, ICP refinement, scored by
    fitness and camera-facing coverage."""

    config_class = RegistrationConfig

    def __init__(self, config: RegistrationConfig | None = None):
        super().__init__(config)
        self._models: dict[str, _Model] = {}

    # ------------------------------------------------------------------ public
    def estimate(self, observation: Observation, name: str, mesh: Mesh | None = None) -> PoseEstimate:
        if name == GRIPPER:  # proprioception, not vision
            return PoseEstimate(observation.tcp_pose, 1.0, {"estimator": "registration", "source": "tcp"})
        if mesh is None:
            raise PluginError(f"pose estimator 'registration' needs the mesh of '{name}' "
                              "(Simulator.object_mesh) to register its cloud")
        if name not in observation.clouds:
            raise FociError(f"pose estimator 'registration': the observation has no cloud of '{name}'; "
                            f"clouds: {', '.join(sorted(observation.clouds)) or 'none'}")
        camera = None
        if self.config.use_camera and observation.camera is not None:
            camera = observation.camera.extrinsics.translation
        return self.register(observation.clouds[name], mesh, camera)

    def register(self, points: np.ndarray, mesh: Mesh, camera_position: np.ndarray | None = None) -> PoseEstimate:
        """World pose of `mesh`'s object from its observed world-frame `points`.

        `camera_position` (world) enables the coverage score; without it only fitness counts.
        Fewer than `min_points` points give confidence 0 and `info["failure"]`.
        """
        started = time.perf_counter()
        cfg = self.config
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        points = points[np.all(np.isfinite(points), axis=1)]
        model = self._model(mesh)
        count = len(voxel_downsample(points, model.voxel)[0])
        if count < cfg.min_points:
            centre = points.mean(axis=0) if len(points) else np.zeros(3)
            return PoseEstimate(Pose.from_rt(None, centre), 0.0, {
                "estimator": "registration", "failure": f"{count} observed points (< {cfg.min_points})",
                "points": int(len(points)), "seconds": time.perf_counter() - started})
        camera = None if camera_position is None else np.asarray(camera_position, dtype=np.float64)
        fine = _level(points, model.voxel, camera=camera)
        coarse = _level(points, model.coarse.voxel, camera=camera)
        rng = np.random.default_rng(cfg.seed)
        # Sparse views (a far or low-resolution camera) leave gaps wider than the voxel between
        # observed points; coverage must not count those gaps as unseen surface.
        spacing = float(np.median(cKDTree(points).query(points, k=2)[0][:, 1]))
        reach = 1.5 * spacing

        hypotheses = self._grid_hypotheses(fine.points, model, camera)
        if cfg.global_method != "none":
            scene_features = self._fpfh(fine.cloud, model.voxel)
            if cfg.global_method in ("ransac", "both"):
                hypotheses += self._ransac(fine.points, scene_features, model, rng)
            if cfg.global_method in ("fgr", "both"):
                hypotheses.append(self._fgr(fine.cloud, scene_features, model))

        coarse_distance = max(4 * model.voxel, 0.25 * model.diameter)
        for h in hypotheses:
            h.transform = self._icp(coarse, model.coarse, h.transform, coarse_distance, cfg.coarse_iterations)
            self._score(h, coarse, model.coarse, model.raycaster, camera, reach)
        best = self._distinct_best(hypotheses, cfg.refine_top, model.voxel)
        for h in best:
            half = max(cfg.fine_iterations // 2, 1)
            h.transform = self._icp(fine, model.fine, h.transform, 3 * model.voxel, half)
            h.transform = self._icp(fine, model.fine, h.transform, cfg.inlier_distance * model.voxel,
                                    cfg.fine_iterations - half, fine=True)
            self._score(h, fine, model.fine, model.raycaster, camera, reach)
        winner = max(best, key=lambda h: h.score)
        pose = Pose(np.linalg.inv(winner.transform))
        return PoseEstimate(pose, float(np.clip(winner.fitness * winner.coverage * (1 - winner.violation), 0, 1)), {
            "estimator": "registration", "fitness": winner.fitness, "coverage": winner.coverage,
            "violation": winner.violation, "inlier_rmse": winner.rmse, "hypothesis": winner.origin,
            "hypotheses": len(hypotheses), "points": int(len(points)), "voxel": model.voxel,
            "seconds": time.perf_counter() - started})

    # ------------------------------------------------------------------ model
    def _model(self, mesh: Mesh) -> _Model:
        digest = hashlib.sha1(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes()
                              + np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes()).hexdigest()
        if digest in self._models:
            return self._models[digest]
        cfg = self.config
        extent = np.ptp(np.asarray(mesh.vertices, dtype=np.float64), axis=0)
        diameter = float(np.linalg.norm(extent))
        voxel = cfg.voxel_size or float(np.clip(diameter / 40.0, cfg.min_voxel, cfg.max_voxel))
        rng = np.random.default_rng(cfg.seed)
        samples, normals = sample_surface(mesh, cfg.model_points, rng)
        samples, normals = _outer_surface(mesh, samples, normals, diameter)
        fine, coarse = _level(samples, voxel, normals), _level(samples, 2 * voxel, normals)
        raycaster = _open3d().t.geometry.RaycastingScene()
        raycaster.add_triangles(np.asarray(mesh.vertices, dtype=np.float32), np.asarray(mesh.faces, dtype=np.uint32))
        model = _Model(fine, coarse, raycaster, self._fpfh(fine.cloud, voxel), diameter)
        self._models[digest] = model
        return model

    @staticmethod
    def _fpfh(cloud, voxel: float) -> np.ndarray:
        o3d = _open3d()
        feature = o3d.pipelines.registration.compute_fpfh_feature(
            cloud, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel, max_nn=100))
        return np.asarray(feature.data).T.copy()

    # ------------------------------------------------------------------ hypotheses
    def _grid_hypotheses(self, scene: np.ndarray, model: _Model, camera: np.ndarray | None) -> list[_Hypothesis]:
        """Rotations spread over SO(3); each placed so that the centroid of its camera-facing
        model surface lands on the observed centroid."""
        count = self.config.rotation_grid
        if count == 0:
            return []
        centroid = scene.mean(axis=0)
        out = []
        surface, normals = model.coarse.points, model.coarse.normals
        for rot in super_fibonacci_rotations(count):
            visible = surface
            if camera is not None:
                view = rot.T @ (camera - centroid)  # camera direction in the object frame
                facing = normals @ (view / np.linalg.norm(view)) > 0.2
                if facing.any():
                    visible = surface[facing]
            translation = centroid - rot @ visible.mean(axis=0)
            obj = Pose.from_rt(rot, translation)
            out.append(_Hypothesis(obj.inv().matrix, "grid"))
        return out

    def _ransac(self, scene: np.ndarray, scene_features: np.ndarray, model: _Model,
                rng: np.random.Generator) -> list[_Hypothesis]:
        """Seeded RANSAC over nearest-feature matches: triples passing an edge-length check give
        Kabsch transforms, ranked by how many matches they bring within 2 voxels."""
        cfg = self.config
        _, match = cKDTree(model.features).query(scene_features, k=1)
        src, dst = scene, model.fine.points[match]
        threshold = 2.0 * model.voxel
        kept_t, kept_n = [], []
        batch = 2000
        for start in range(0, cfg.ransac_iterations, batch):
            b = min(batch, cfg.ransac_iterations - start)
            idx = rng.integers(len(src), size=(b, 3))
            s, d = src[idx], dst[idx]
            edges_s = np.linalg.norm(s - np.roll(s, 1, axis=1), axis=2)
            edges_d = np.linalg.norm(d - np.roll(d, 1, axis=1), axis=2)
            ok = np.all((edges_s > model.voxel) & (edges_d > 0.9 * edges_s) & (edges_s > 0.9 * edges_d), axis=1)
            if not ok.any():
                continue
            transforms = _kabsch(s[ok], d[ok])
            moved = np.einsum("bij,nj->bni", transforms[:, :3, :3], src) + transforms[:, None, :3, 3]
            inliers = np.sum(np.linalg.norm(moved - dst[None], axis=2) < threshold, axis=1)
            kept_t.append(transforms)
            kept_n.append(inliers)
        if not kept_t:
            return []
        transforms, inliers = np.concatenate(kept_t), np.concatenate(kept_n)
        order = np.argsort(-inliers, kind="stable")
        out: list[_Hypothesis] = []
        for i in order:
            if inliers[i] < 3 or len(out) >= cfg.ransac_hypotheses:
                break
            if all(not self._same(transforms[i], h.transform, model.voxel) for h in out):
                out.append(_Hypothesis(transforms[i], "ransac"))
        return out

    def _fgr(self, scene_cloud, scene_features: np.ndarray, model: _Model) -> _Hypothesis:
        o3d = _open3d()
        reg = o3d.pipelines.registration

        def feature(data):
            f = reg.Feature()
            f.data = np.ascontiguousarray(data.T)
            return f

        result = reg.registration_fgr_based_on_feature_matching(
            scene_cloud, model.fine.cloud, feature(scene_features), feature(model.features),
            reg.FastGlobalRegistrationOption(maximum_correspondence_distance=2 * model.voxel))
        return _Hypothesis(np.asarray(result.transformation).copy(), "fgr")

    # ------------------------------------------------------------------ refinement and scores
    def _icp(self, scene: _Level, model: _Level, init: np.ndarray, distance: float, iterations: int,
             fine: bool = False) -> np.ndarray:
        reg = _open3d().pipelines.registration
        criteria = reg.ICPConvergenceCriteria(relative_fitness=1e-7, relative_rmse=1e-7, max_iteration=iterations)
        if fine and self.config.refinement == "gicp":
            result = reg.registration_generalized_icp(scene.cloud, model.cloud, distance, init,
                                                      reg.TransformationEstimationForGeneralizedICP(), criteria)
        else:
            result = reg.registration_icp(scene.cloud, model.cloud, distance, init,
                                          reg.TransformationEstimationPointToPlane(), criteria)
        if len(result.correspondence_set) < 3:  # ICP found nothing to pull on; keep the start
            return init
        return np.asarray(result.transformation).copy()

    def _score(self, h: _Hypothesis, scene: _Level, model: _Level, raycaster, camera: np.ndarray | None,
               gap: float) -> None:
        """Fitness, coverage (model points seen within max(inlier distance, `gap`) of an observed
        point), violation and RMSE of `h`, and its score."""
        threshold = self.config.inlier_distance * model.voxel
        rot, trans = h.transform[:3, :3], h.transform[:3, 3]
        dist, _ = model.tree.query(scene.points @ rot.T + trans, k=1, distance_upper_bound=threshold)
        inside = np.isfinite(dist)
        h.fitness = float(inside.mean())
        h.rmse = float(np.sqrt(np.mean(dist[inside] ** 2))) if inside.any() else np.inf
        h.coverage, h.violation = 1.0, 0.0
        if camera is not None:
            # Ray casting against the mesh in its own frame, from the camera placed by `h`: the
            # camera must see the model points it would see (coverage), and must not have seen
            # any observed point through the posed mesh (violation).
            eye = rot @ camera + trans
            distance, first = _first_hits(raycaster, eye, model.points)
            visible = first >= distance - 0.5 * model.voxel
            if visible.any():
                world = (model.points[visible] - trans) @ rot  # rot.T applied row-wise
                d, _ = scene.tree.query(world, k=1, distance_upper_bound=max(threshold, gap))
                h.coverage = float(np.isfinite(d).mean())
            else:
                h.coverage = 0.0
            probe = scene.points[:: max(1, len(scene.points) // 1500)] @ rot.T + trans
            distance, first = _first_hits(raycaster, eye, probe)
            h.violation = float(np.mean(first < distance - max(threshold, 0.003)))
        rmse_term = h.rmse / threshold if np.isfinite(h.rmse) else 1.0
        h.score = h.fitness * h.coverage * (1.0 - h.violation) - 0.05 * rmse_term

    @staticmethod
    def _same(a: np.ndarray, b: np.ndarray, voxel: float) -> bool:
        rel = np.linalg.inv(a) @ b
        return bool(np.linalg.norm(rel[:3, 3]) < 2 * voxel and rotation_angle(rel[:3, :3]) < np.radians(10))

    def _distinct_best(self, hypotheses: list[_Hypothesis], count: int, voxel: float) -> list[_Hypothesis]:
        out: list[_Hypothesis] = []
        for h in sorted(hypotheses, key=lambda h: -h.score):
            if len(out) >= count:
                break
            if all(not self._same(h.transform, o.transform, voxel) for o in out):
                out.append(h)
        return out

