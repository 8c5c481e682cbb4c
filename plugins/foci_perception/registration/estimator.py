"""The `registration` pose estimator: model-based 6-DoF pose from a single-view partial cloud, the
classical stand-in for the paper's FoundationPose (which needs network weights that cannot be
loaded here). The stages of `register` are described in the package docstring."""

from __future__ import annotations

import functools
import hashlib
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from foci_core.errors import FociError, PluginError
from foci_core.geometry.se3 import Pose
from foci_core.parts.interfaces import PoseEstimator
from foci_core.perception.pointcloud import voxel_downsample
from foci_core.types import GRIPPER, CameraInfo, Mesh, Observation, PoseEstimate

from ..config import RegistrationConfig
from .colour import classify_colors
from .hypotheses import (
    Hypothesis,
    distinct_best,
    envelope_turns,
    fgr,
    grid_hypotheses,
    plane_hypotheses,
    ransac,
    same_pose,
)
from .icp import batched_point_to_plane, open3d_icp
from .levels import Level, build_level, fpfh
from .model import Model, build_model, coarse_distance
from .scale import ScaleFit, scaled_mesh
from .scoring import score
from .visibility import View


@dataclass
class Scene:
    """The observed side of one registration."""

    points: np.ndarray  # (N, 3) finite observed world points
    fine: Level  # at the model's voxel
    coarse: Level  # at the model's coarse voxel
    view: View | None  # the camera, when known
    reach: float  # 1.5 point spacings: gaps this wide between observed points are not unseen surface
    labels: np.ndarray | None  # (N,) colour class of each point, when colours are used

    @property
    def oriented(self) -> bool:
        """Whether the scene normals point at the camera (only when it is known)."""
        return self.view is not None


class RegistrationEstimator(PoseEstimator):
    """Mesh-to-partial-cloud registration: FPFH + RANSAC hypotheses, ICP refinement, scored by
    fitness and camera-facing coverage."""

    config_class = RegistrationConfig

    def __init__(self, config: RegistrationConfig | None = None):
        super().__init__(config)
        self._models: dict[str, Model] = {}

    # ------------------------------------------------------------------ public
    def estimate(self, observation: Observation, name: str, mesh: Mesh | None = None) -> PoseEstimate:
        if name == GRIPPER:  # proprioception, not vision
            return PoseEstimate(observation.tcp_pose, 1.0, {"estimator": "registration", "source": "tcp"})
        if mesh is None:
            raise PluginError(
                f"pose estimator 'registration' needs the mesh of '{name}' "
                "(Simulator.object_mesh) to register its cloud"
            )
        if name not in observation.clouds:
            raise FociError(
                f"pose estimator 'registration': the observation has no cloud of '{name}'; "
                f"clouds: {', '.join(sorted(observation.clouds)) or 'none'}"
            )
        camera = observation.camera if self.config.use_camera else None
        others = [c for n, c in observation.clouds.items() if n != name and len(c)]
        occluders = np.concatenate(others) if others else None
        robot = None
        if self.config.robot_occludes and observation.robot_cloud is not None and len(observation.robot_cloud):
            robot = observation.robot_cloud  # the arm in front of the object hides it
        colors = (observation.colors or {}).get(name) if self.config.use_color else None
        points = observation.clouds[name]
        register = functools.partial(
            self.register, points, camera=camera, occluders=occluders, colors=colors, robot=robot
        )
        if self.config.fit_scale:
            return self._register_scaled(register, mesh, points, camera, occluders, robot)
        return register(mesh)

    def _register_scaled(
        self,
        register: Callable[[Mesh], PoseEstimate],
        mesh: Mesh,
        points: np.ndarray,
        camera: CameraInfo | np.ndarray | None,
        occluders: np.ndarray | None,
        robot: np.ndarray | None,
    ) -> PoseEstimate:
        """`register` (the observation's, taking a mesh) with one uniform scale of `mesh` fitted
        too (`scale.py`): the pose is that of the scaled model, `info["scale"]` the scale."""
        first = register(mesh)
        if "failure" in first.info:
            return first
        model = self.model(mesh)
        finite = np.asarray(points, float)
        finite = finite[np.all(np.isfinite(finite), axis=1)]

        def closest(local: np.ndarray) -> np.ndarray:
            import open3d as o3d

            found = model.raycaster.compute_closest_points(o3d.core.Tensor(local.astype(np.float32)))
            return found["points"].numpy().astype(np.float64)

        if not isinstance(camera, CameraInfo):
            raise PluginError("pose estimator 'registration': fit_scale needs the camera (its intrinsics and pose)")
        view = View(camera.extrinsics.translation, camera, occluders, robot=robot)
        fitted, _ = ScaleFit(finite, closest, model.raycaster, view, model.voxel).fit(
            first.pose.matrix, self.config.scale_range
        )
        final = register(scaled_mesh(mesh, fitted))
        if "failure" in final.info:
            return first
        return PoseEstimate(final.pose, final.confidence, {**final.info, "scale": fitted, "rigid": first.info})

    def register(
        self,
        points: np.ndarray,
        mesh: Mesh,
        camera: CameraInfo | np.ndarray | None = None,
        occluders: np.ndarray | None = None,
        colors: np.ndarray | None = None,
        robot: np.ndarray | None = None,
    ) -> PoseEstimate:
        """World pose of `mesh`'s object from its observed world-frame `points`.

        `camera` (the CameraInfo, or only the camera's world position) enables the coverage and
        violation scores; without it only fitness counts. With a CameraInfo, surface outside the
        image or behind `occluders` (world points of other objects) or `robot` (world points of
        the robot's links) is not expected to be seen; the confidence is scaled by the share of
        the surface the robot leaves in view, since a pose fitted to a hand-covered sliver may fit
        well and still be poorly pinned down.
        `colors` ((N, 3) uint8, row by row with `points`) add the colour agreement to the score
        when the mesh has vertex colours of two hues or more and `use_color` is on.
        Fewer than `min_points` points give confidence 0 and `info["failure"]`.
        """
        started = time.perf_counter()
        model = self.model(mesh)
        points, labels = self._observed(points, colors, model)
        count = len(voxel_downsample(points, model.voxel)[0])
        if count < self.config.min_points:
            centre = points.mean(axis=0) if len(points) else np.zeros(3)
            return PoseEstimate(
                Pose.from_rt(None, centre),
                0.0,
                {
                    "estimator": "registration",
                    "failure": f"{count} observed points (< {self.config.min_points})",
                    "points": int(len(points)),
                    "seconds": time.perf_counter() - started,
                },
            )
        scene = self._scene(points, labels, model, camera, occluders, robot)
        hypotheses = self._hypotheses(scene, model)
        self._coarse_search(hypotheses, scene, model)
        candidates = self._candidates(hypotheses, scene, model)
        self._refine(candidates, scene, model)
        candidates = self._polish(candidates, scene, model)
        candidates += self._leader_turns(candidates, scene, model)
        winner = self._choose(candidates)
        ties = self._ties(winner, candidates, scene, model) if labels is not None else []
        pose = Pose(np.linalg.inv(winner.transform))
        confidence = winner.fitness * winner.coverage * (1 - winner.violation) * winner.color * winner.unhidden
        info = {
            "estimator": "registration",
            "fitness": winner.fitness,
            "coverage": winner.coverage,
            "unhidden": winner.unhidden,
            "violation": winner.violation,
            "inlier_rmse": winner.rmse,
            "hypothesis": winner.origin,
            "hypotheses": len(hypotheses),
            "points": int(len(points)),
            "voxel": model.voxel,
        }
        if labels is not None:
            info["color"], info["color_votes"] = winner.color, winner.voted
        if ties:
            info["ties"] = [np.linalg.inv(t.transform).tolist() for t in ties]
        info["seconds"] = time.perf_counter() - started
        return PoseEstimate(pose, float(np.clip(confidence, 0, 1)), info)

    def model(self, mesh: Mesh) -> Model:
        """The registration model of `mesh`, built once per distinct mesh (and colours)."""
        colors = b"" if mesh.vertex_colors is None else np.ascontiguousarray(mesh.vertex_colors, np.uint8).tobytes()
        digest = hashlib.sha1(
            np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes()
            + np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes()
            + colors
        ).hexdigest()
        if digest not in self._models:
            self._models[digest] = build_model(mesh, self.config)
        return self._models[digest]

    # ------------------------------------------------------------------ stages
    def _observed(
        self, points: np.ndarray, colors: np.ndarray | None, model: Model
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """The finite observed points, and their colour classes where colours can be used."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        finite = np.all(np.isfinite(points), axis=1)
        if colors is not None and len(colors) != len(points):
            colors = None  # not aligned with the points: better no colour than wrong colour
        labels = None
        if colors is not None and self.config.use_color and model.palette is not None:
            labels = classify_colors(np.asarray(colors).reshape(-1, 3)[finite], model.palette)
        return points[finite], labels

    def _scene(
        self,
        points: np.ndarray,
        labels: np.ndarray | None,
        model: Model,
        camera: CameraInfo | np.ndarray | None,
        occluders: np.ndarray | None,
        robot: np.ndarray | None = None,
    ) -> Scene:
        if isinstance(camera, CameraInfo):
            view = View(camera.extrinsics.translation, camera, occluders, robot=robot)
        else:
            view = None if camera is None else View(camera)
        position = None if view is None else view.position
        # Sparse views (a far or low-resolution camera) leave gaps wider than the voxel between
        # observed points; normals need wider neighbourhoods there, and coverage must not count
        # those gaps as unseen surface.
        raw_tree = cKDTree(points)
        spacing = float(np.median(raw_tree.query(points, k=2)[0][:, 1]))
        fine = build_level(points, model.voxel, camera=position, spacing=spacing)
        coarse = build_level(points, model.coarse.voxel, camera=position, spacing=spacing)
        if labels is not None:  # a voxel mean takes the colour class of the raw point nearest it
            fine.labels = labels[raw_tree.query(fine.points, k=1)[1]]
            coarse.labels = labels[raw_tree.query(coarse.points, k=1)[1]]
        return Scene(points, fine, coarse, view, 1.5 * spacing, labels)

    def _hypotheses(self, scene: Scene, model: Model) -> list[Hypothesis]:
        """Every start: rotation grid, planes, and the configured global method(s)."""
        cfg = self.config
        rng = np.random.default_rng(cfg.seed)
        position = None if scene.view is None else scene.view.position
        hypotheses = grid_hypotheses(scene.fine.points, model, position, cfg.rotation_grid)
        hypotheses += plane_hypotheses(scene.fine, model)
        if cfg.global_method != "none":
            scene_features = fpfh(scene.fine.cloud, model.voxel)
            if cfg.global_method in ("ransac", "both"):
                hypotheses += ransac(
                    scene.fine.points, scene_features, model, rng, cfg.ransac_iterations, cfg.ransac_hypotheses
                )
            if cfg.global_method in ("fgr", "both"):
                hypotheses.append(fgr(scene.fine.cloud, scene_features, model))
        return hypotheses

    def _score(
        self,
        hypotheses: list[Hypothesis],
        scene: Scene,
        level: Level,
        model_level: Level,
        model: Model,
        thin: bool = True,
    ) -> None:
        score(
            hypotheses, level, model_level, model.raycaster, scene.view, scene.reach, self.config.inlier_distance, thin
        )

    def _coarse_search(self, hypotheses: list[Hypothesis], scene: Scene, model: Model) -> None:
        """Every start moved by a batched coarse ICP, then scored on the coarse levels."""
        # A few hundred points steer the coarse stage as well as all of them, at a fraction of the cost.
        coarse = scene.coarse
        stride = max(1, len(coarse.points) // 200)
        moved = batched_point_to_plane(
            coarse.points[::stride],
            model.coarse,
            model.grid.query,
            np.stack([h.transform for h in hypotheses]),
            coarse_distance(model.diameter, model.voxel),
            self.config.coarse_iterations,
            coarse.normals[::stride],
            scene.oriented,
            min_agreement=-0.5,
        )
        for h, transform in zip(hypotheses, moved):
            h.transform = transform
        self._score(hypotheses, scene, coarse, model.coarse, model)

    def _candidates(self, hypotheses: list[Hypothesis], scene: Scene, model: Model) -> list[Hypothesis]:
        """The best distinct poses, the two leaders' envelope turns (scored) among them; the turns
        join `hypotheses`."""
        cfg = self.config
        best = distinct_best(hypotheses, cfg.refine_top, model.voxel)
        turns = envelope_turns(best[:2], model)
        if turns:
            self._score(turns, scene, scene.coarse, model.coarse, model)
        hypotheses += turns
        return distinct_best(hypotheses, cfg.refine_top, model.voxel)

    def _point_to_plane(self, transforms: np.ndarray, scene: Scene, model: Model, stages) -> np.ndarray:
        """Fine point-to-plane ICP whose matches must agree in normal, over (distance, iterations) stages."""

        def nearest(points):
            _, index = model.fine.tree.query(points.reshape(-1, 3), k=1)
            return index.reshape(points.shape[:-1]), np.ones(points.shape[:-1], dtype=bool)

        for distance, iterations in stages:
            transforms = batched_point_to_plane(
                scene.fine.points,
                model.fine,
                nearest,
                transforms,
                distance,
                iterations,
                scene.fine.normals,
                scene.oriented,
            )
        return transforms

    def _refine(self, candidates: list[Hypothesis], scene: Scene, model: Model) -> None:
        """Each candidate refined on the fine levels (Generalized ICP or point-to-plane), scored."""
        cfg = self.config
        half = max(cfg.fine_iterations // 2, 1)
        near = cfg.inlier_distance * model.voxel
        if cfg.refinement == "gicp":
            for h in candidates:
                h.transform = open3d_icp(scene.fine, model.fine, h.transform, 3 * model.voxel, half)
                h.transform = open3d_icp(
                    scene.fine, model.fine, h.transform, near, cfg.fine_iterations - half, generalized=True
                )
        else:
            transforms = self._point_to_plane(
                np.stack([h.transform for h in candidates]),
                scene,
                model,
                ((3 * model.voxel, half), (near, cfg.fine_iterations - half)),
            )
            for h, transform in zip(candidates, transforms):
                h.transform = transform
        self._score(candidates, scene, scene.fine, model.fine, model, thin=False)

    def _polish(self, candidates: list[Hypothesis], scene: Scene, model: Model) -> list[Hypothesis]:
        """After Generalized ICP, the two leaders polished by a point-to-plane pass, kept where
        clearly better."""
        cfg = self.config
        if cfg.refinement != "gicp" or cfg.polish_margin <= 0:
            return candidates
        # Where a model face can slide within the seen surface (a drawer front rolling about its
        # normal, held only by its handle) Generalized ICP may stop degrees off; matches that
        # must agree in normal then pull on the edges. Tried on the two leaders only (it is a
        # local fix, not a new start).
        candidates.sort(key=lambda h: -h.score)
        leaders = candidates[:2]
        stage = ((cfg.inlier_distance * model.voxel, max(cfg.fine_iterations // 4, 1)),)
        polished = [
            Hypothesis(t, h.origin + "+polish")
            for h, t in zip(
                leaders, self._point_to_plane(np.stack([h.transform for h in leaders]), scene, model, stage)
            )
        ]
        self._score(polished, scene, scene.fine, model.fine, model, thin=False)
        return [p if p.score > h.score + cfg.polish_margin else h for h, p in zip(leaders, polished)] + candidates[2:]

    def _leader_turns(self, candidates: list[Hypothesis], scene: Scene, model: Model) -> list[Hypothesis]:
        """The refined leader turned by each envelope rotation not already among the candidates,
        scored on the fine levels. Where the mesh's outside has that symmetry (a square plate
        turned a quarter about its normal, told apart only by small slots) a turn fits as well
        as the leader, and the search may not have refined it: the choice can only break a tie
        between poses it holds."""
        cfg = self.config
        if not (cfg.leader_turns or cfg.upright_turns) or len(model.envelope) <= 1:
            return []
        leader = max(candidates, key=lambda h: h.score)
        turned = envelope_turns([leader], model)
        if not cfg.leader_turns:
            # only the turns that stand a leader up that does not stand: cheap where objects stand
            rise = _uprightness(leader.transform)
            if rise >= UPRIGHT:
                return []
            turned = [t for t in turned if _uprightness(t.transform) > rise + 0.1]
        turns = [
            Hypothesis(t.transform, leader.origin + "+turn")
            for t in turned
            if not any(same_pose(t.transform, c.transform, model.voxel) for c in candidates)
        ]
        if turns:
            # fitted again as the candidates were: the leader's fit carries details a turn does not match
            self._refine(turns, scene, model)
        return turns

    def _ties(self, winner: Hypothesis, candidates: list[Hypothesis], scene: Scene, model: Model) -> list[Hypothesis]:
        """The winner turned by the rotations of its box onto itself whose shape fits as well as
        its own (within `upright_margin`), where its colours cannot be trusted to tell them apart:
        fewer than `tie_votes` of its inliers show a colour of the model's (a peg repainted: its
        colours then vote at random, and its two ends are alike)."""
        cfg = self.config
        if winner.voted >= cfg.tie_votes or len(model.envelope) <= 1:
            return []
        turns = []
        for t in envelope_turns([winner], model):
            known = next((c for c in candidates if same_pose(t.transform, c.transform, model.voxel)), None)
            turns.append(known or Hypothesis(t.transform, winner.origin + "+tie"))
        fresh = [t for t in turns if t.origin.endswith("+tie")]
        if fresh:
            self._refine(fresh, scene, model)

        def shape(h: Hypothesis) -> float:
            return h.fitness * h.coverage * (1.0 - h.violation)

        close = [t for t in turns if shape(t) >= shape(winner) - cfg.upright_margin]
        return [t for t in close if not same_pose(t.transform, winner.transform, model.voxel)]

    def _choose(self, candidates: list[Hypothesis]) -> Hypothesis:
        """The best score; among near ties, the most upright."""
        winner = max(candidates, key=lambda h: h.score)
        margin = self.config.upright_margin
        if margin > 0:
            # A near tie is a view that cannot tell the poses apart (an open-fronted box seen from
            # the front looks the same upside down); objects usually stand as modelled.
            close = [h for h in candidates if h.score >= winner.score - margin]
            up = np.array([_uprightness(h.transform) for h in close])
            winner = max((h for h, u in zip(close, up) if u >= up.max() - 0.1), key=lambda h: h.score)
        return winner


UPRIGHT = float(np.cos(np.radians(25)))  # a leader this close to its modelled upright stands


def _uprightness(transform: np.ndarray) -> float:
    """How nearly a hypothesis (world to model) stands as modelled: its z axis along world +z."""
    return float(np.linalg.inv(transform)[2, 2])
