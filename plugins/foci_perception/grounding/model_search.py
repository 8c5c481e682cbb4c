"""The `model-search` grounding: each task object found in the camera's picture by its model.

1. the robot's own points, by its link meshes posed at the measured joint state (`self_filter`);
2. the table, the largest near-horizontal plane of the rest (`table`);
3. what stands on it, cut into clusters (`clusters`); a cluster holding several objects' own
   colours is cut by colour (a cube on a cube, a drawer in its cabinet), and the clusters at a
   closed gripper's TCP join (the fingers cut a held object in two);
4. each object scored against each cluster by size and colour (`search`); where a runner-up
   comes close, a registration of the model decides by shape, so that a look-alike (same shape
   in another colour, or same colour in another shape) does not win; best pairs first;
5. table points at an object's foot, of its colour, given back to it; markers (no body) found as
   the largest off-colour patch on the table;
6. an object held at the last picture and not found now is carried with the TCP (the fingers
   hide it).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import numpy as np
from scipy.spatial import Delaunay, QhullError, cKDTree

from foci_core.errors import PluginError
from foci_core.geometry.se3 import Pose
from foci_core.parts.interfaces import Grounding
from foci_core.types import (
    CameraFrame,
    Grounded,
    Mesh,
    RobotDescription,
    RobotState,
    TaskSpec,
)

from ..registration.colour import chromaticity
from ..registration.scale import scaled_mesh
from .clusters import voxel_clusters
from .config import ModelSearchConfig
from .depth_filtered import DepthFiltered
from .search import (
    ModelCue,
    best_scale,
    cluster_extents,
    colour_score,
    colour_split,
    model_cue,
    size_score,
    standing_axis,
)
from .self_filter import RobotSurface, robot_mask
from .shape_split import ShapeSplit
from .table import split_table

_SURFACES: dict[tuple[str, float], RobotSurface] = {}  # one per robot model and sampling, per process
_TCP_REACH = 0.03  # clusters this close to a closed gripper's TCP are one held object
_TABLE_BIN, _TABLE_SHARE = 0.02, 0.15  # chromaticity bins; a bin this much of the table is its colour
# an object's colours count only where a cluster of its size shows them this closely (closeness
# exp(-(d / color_sigma)^2), d the chromaticity distance): else it was repainted since its scan
_COLOUR_SHOWN = 0.25
_PLAUSIBLE_SIZE = 0.3  # a size cue this high: a cluster that may be the object
_MARKER_SPAN = 0.3  # a marker drawn on the table is at most this wide (m)


def robot_surface(urdf, spacing: float) -> RobotSurface:
    key = (str(urdf), float(spacing))
    if key not in _SURFACES:
        _SURFACES[key] = RobotSurface(urdf, spacing)
    return _SURFACES[key]


def _colour_cue(closeness: np.ndarray, sizes: np.ndarray, floor: float) -> np.ndarray:
    """(objects, clusters) colour cue from each pair's closeness of colour (0-1, no floor): the
    floor plus the rest by closeness, where some cluster of the object's size shows the object's
    colour; 1 throughout for an object no cluster of its size shows in its colours (repainted
    since its scan): then any colour a cluster shows is chance, and chance must not outweigh
    size and shape."""
    plausible = sizes >= _PLAUSIBLE_SIZE
    shown = np.max(np.where(plausible, closeness, 0.0), axis=1, initial=0.0) >= _COLOUR_SHOWN
    return np.where(shown[:, None], floor + (1.0 - floor) * closeness, 1.0)


class ModelSearchGrounding(ShapeSplit, DepthFiltered, Grounding):
    config_class = ModelSearchConfig

    def __init__(self, config: ModelSearchConfig | None = None):
        super().__init__(config)
        self._cues: dict[int, tuple[Mesh, ModelCue]] = {}  # id(model) -> (model, its cue)
        self._registration = None
        self._last: dict[str, tuple[np.ndarray, np.ndarray, bool]] = {}  # name -> (points, tcp, held)
        self._last_colors: dict[str, np.ndarray] = {}
        self.last_info: dict[str, Any] = {}  # what the last picture gave: seconds, clusters, scores
        self._scores: dict[str, Any] | None = None

    def begin_episode(self, seed: int) -> None:
        # an episode's models are its own (a peg drawn anew): cues of the last ones go
        self._last, self._last_colors, self._cues = {}, {}, {}

    # ------------------------------------------------------------------ the part
    def ground(self, frame: CameraFrame, robot: RobotState, task: TaskSpec, models: dict[str, Mesh | None]) -> Grounded:
        cfg = self.config
        started = time.perf_counter()
        self._scores = None
        frame = self.seen(frame)
        points = np.asarray(frame.points, dtype=np.float64)
        n = len(points)
        on_robot = self._robot_mask(points, robot)
        free = np.nonzero(~on_robot)[0]
        split = split_table(
            points[free],
            cfg.table_band,
            cfg.workspace_reach,
            robot.base_pose.translation[:2],
            cfg.max_height,
            cfg.plane_tolerance,
            cfg.seed,
        )
        above = free[split.above]
        heights = np.full(n, -np.inf)
        heights[free] = split.height
        if frame.colors is not None:
            chroma, bright = chromaticity(frame.colors)
        else:
            chroma, bright = np.zeros((n, 2)), np.zeros(n, dtype=bool)
        bodies = [o for o in task.objects if o not in task.markers and models.get(o) is not None]
        cues = {o: self._cue(models[o]) for o in bodies}
        clusters = [above[c] for c in voxel_clusters(points[above], cfg.cluster_cell, cfg.min_cluster_points)]
        closed_tcp = robot.tcp_pose.translation if robot.gripper_closed else None
        if robot.gripper_closed:
            clusters = self._join_at_tcp(clusters, points, robot.tcp_pose.translation)
        clusters = self._split_by_colour(clusters, points, chroma, bright, cues)
        clusters, claimed = self._split_by_shape(
            clusters, task, bodies, cues, points, heights, chroma, bright, frame, models, on_robot
        )
        rest = [o for o in bodies if o not in claimed]
        found = {
            **claimed,
            **self._assign(rest, cues, clusters, points, heights, chroma, bright, frame, models, on_robot, closed_tcp),
        }
        band = free[(split.height > -cfg.table_band) & (split.height <= cfg.table_band) & ~split.above]
        lit = band[bright[band]]
        table_chroma = np.median(chroma[lit[:: max(1, len(lit) // 5000)]], axis=0) if len(lit) else None
        found = self._reclaim(found, band, points, chroma, bright, table_chroma)
        for marker, index in self._markers(task, band, found, points, chroma, bright, table_chroma).items():
            found[marker] = index
        clouds, colors = self._carry(task, found, points, frame.colors, robot)
        taken = np.zeros(n, dtype=bool)
        for index in found.values():
            taken[index] = True
        scene = ~on_robot & ~taken
        self.last_info = {
            "seconds": time.perf_counter() - started,
            "clusters": len(clusters),
            "scores": self._scores,
            "table_normal": None if split.plane is None else split.plane.normal.tolist(),
        }
        return Grounded(clouds=clouds, colors=colors, robot_cloud=points[on_robot], scene_cloud=points[scene])

    # ------------------------------------------------------------------ steps
    def _robot_mask(self, points: np.ndarray, robot: RobotState) -> np.ndarray:
        cfg = self.config
        description = robot.description
        if isinstance(description, RobotDescription):
            urdf, held, arm = description.urdf, description.held(), description.arm_joints
        elif isinstance(description, Mapping) and description.get("urdf"):
            urdf, held, arm = description["urdf"], {}, None
        else:
            raise PluginError(
                "grounding 'model-search' filters the robot out by its own model, but the robot "
                f"state names no URDF (description: {description!r}); give "
                "Simulator.robot_description() or a demo recorded with its robot_description"
            )
        surface = robot_surface(urdf, cfg.robot_spacing)
        return robot_mask(
            surface,
            points,
            robot.qpos,
            robot.base_pose,
            robot.gripper_closed,
            held,
            arm,
            cfg.robot_margin,
            cfg.finger_margin,
            robot.gripper_width,
        )

    def _cue(self, mesh: Mesh) -> ModelCue:
        key = id(mesh)
        if key not in self._cues or self._cues[key][0] is not mesh:
            self._cues[key] = (mesh, model_cue(mesh))
        return self._cues[key][1]

    def _join_at_tcp(self, clusters: list[np.ndarray], points: np.ndarray, tcp: np.ndarray) -> list[np.ndarray]:
        """The clusters reaching within _TCP_REACH of a closed gripper's TCP, as one: the fingers
        cut what they hold into pieces."""
        near = [i for i, c in enumerate(clusters) if np.min(np.linalg.norm(points[c] - tcp, axis=1)) < _TCP_REACH]
        if len(near) < 2:
            return clusters
        joined = np.concatenate([clusters[i] for i in near])
        return [joined] + [c for i, c in enumerate(clusters) if i not in near]

    def _split_by_colour(self, clusters, points, chroma, bright, cues) -> list[np.ndarray]:
        out = []
        for c in clusters:
            parts = colour_split(points[c], chroma[c], bright[c], cues, self.config.color_sigma)
            out.extend([c] if parts is None else [c[idx] for idx in parts.values()])
        return out

    def _fit_points(self, cloud: np.ndarray, mesh: Mesh, frame: CameraFrame, robot_points: np.ndarray):
        """(registration estimate, (N,) bool: the points on the posed model's surface), or (None, None)."""
        registration = self._registration_estimator()
        estimate = registration.register(cloud, mesh, frame.info, None, None, robot_points)
        if "failure" in estimate.info:
            return None, None
        return estimate, self._model_distance(cloud, mesh, estimate.pose) < 1.5 * registration.model(mesh).voxel

    def _model_distance(self, cloud: np.ndarray, mesh: Mesh, pose: Pose) -> np.ndarray:
        """(N,) distance of world points to the surface of `mesh` posed at `pose`."""
        import open3d as o3d

        model = self._registration_estimator().model(mesh)
        local = pose.inv().apply(cloud).astype(np.float32)
        return model.raycaster.compute_distance(o3d.core.Tensor(local)).numpy().astype(np.float64)

    def _registration_estimator(self):
        if self._registration is None:
            from ..config import RegistrationConfig
            from ..registration import RegistrationEstimator

            params = {**self.config.shape_registration, "seed": self.config.seed, "use_color": False}
            self._registration = RegistrationEstimator(RegistrationConfig(**params))
        return self._registration

    def _assign(
        self, bodies, cues, clusters, points, heights, chroma, bright, frame, models, on_robot, closed_tcp=None
    ) -> dict[str, np.ndarray]:
        """Object -> indices of its points: score every (object, cluster), confirm close calls by
        shape, then take the best pairs first. A cluster at `closed_tcp` (a closed gripper's TCP)
        is held, and sized as it hangs."""
        cfg = self.config
        if not bodies or not clusters:
            return {}
        held = [
            closed_tcp is not None and float(np.min(np.linalg.norm(points[c] - closed_tcp, axis=1))) < _TCP_REACH
            for c in clusters
        ]
        extents = [cluster_extents(points[c], heights[c], h) for c, h in zip(clusters, held)]
        exact = [standing_axis(e, heights[c], h) for e, c, h in zip(extents, clusters, held)]
        scores = np.zeros((len(bodies), len(clusters)))
        # a jointed part may sit inside its anchor (a drawer shows its front); a free object shows its top
        hidden = [1.0 if models[name].joint is not None else cfg.free_hidden for name in bodies]
        sizes, colours = np.zeros_like(scores), np.ones_like(scores)
        for i, name in enumerate(bodies):
            for j, c in enumerate(clusters):
                # a free object's height from the table is seen whole; a jointed part's need not be
                axis = exact[j] if models[name].joint is None else None
                sizes[i, j] = size_score(
                    extents[j], cues[name].extents, cfg.size_tolerance, cfg.model_scales, hidden[i], exact=axis
                )
                colours[i, j] = colour_score(chroma[c], bright[c], cues[name], cfg.color_sigma, 0.0)
        scores = sizes * _colour_cue(colours, sizes, cfg.color_floor)
        # Registration only tells close calls apart (a runner-up within shape_check_ratio of an
        # object's best cluster). It is the costly step, so a close call is registered only when
        # the assignment reaches it: a shape fit is at most 1, so its score bounds its total, and
        # the pair of highest total is found with the fewest fits. Each fit it takes is the one
        # registering every close call would give (an other-coloured twin is never fitted).
        shape = np.ones_like(scores)
        pending = np.zeros(scores.shape, dtype=bool)
        for i in range(len(bodies)):
            close = (scores[i] >= cfg.shape_check_ratio * scores[i].max()) & (scores[i] > 0)
            pending[i] = close if close.sum() >= 2 else False
        fits: dict[tuple[bytes, int, float], float] = {}  # objects of one shape (two cubes) share their fits
        found: dict[str, np.ndarray] = {}
        used: set[int] = set()
        while len(found) < len(bodies) and len(used) < len(clusters):
            total = scores * shape
            total[[i for i, name in enumerate(bodies) if name in found]] = -1.0
            total[:, sorted(used)] = -1.0
            i, j = np.unravel_index(int(np.argmax(total)), total.shape)  # the first of equals, as before
            if total[i, j] < cfg.min_score:
                break
            if pending[i, j]:
                axis = exact[j] if models[bodies[i]].joint is None else None
                shape[i, j] = self._fit_at_size(
                    fits,
                    bodies[i],
                    int(j),
                    clusters[j],
                    extents[j],
                    axis,
                    cues,
                    hidden[i],
                    points,
                    frame,
                    models,
                    on_robot,
                )
                pending[i, j] = False
                continue
            found[bodies[i]] = clusters[j]
            used.add(int(j))
        self._scores = {
            "objects": bodies,
            "size_colour": scores.round(3).tolist(),
            "shape": np.where(pending, np.nan, shape).round(3).tolist(),  # nan: a close call never reached
            "extents": [e.round(3).tolist() for e in extents],
            "sizes": [len(c) for c in clusters],
        }
        self._absorb(
            found,
            [j for j in range(len(clusters)) if j not in used],
            clusters,
            bodies,
            cues,
            points,
            heights,
            chroma,
            bright,
        )
        return found

    def _fit_at_size(
        self, fits, name, j, cluster, extent, exact, cues, hidden, points, frame, models, on_robot
    ) -> float:
        """The shape fit of object `name` to cluster `j`, with the model at the size the cluster's
        extents show where other sizes are allowed; shared by objects of one shape."""
        cfg = self.config
        scale = 1.0
        if cfg.model_scales is not None:  # fitted at the size its cluster shows, not at its scan's
            scale = best_scale(extent, cues[name].extents, cfg.size_tolerance, cfg.model_scales, hidden, exact)
        key = (models[name].geometry_key(), j, scale)
        if key not in fits:
            fits[key] = self._shape_fit(
                points[cluster],
                models[name] if scale == 1.0 else scaled_mesh(models[name], scale),
                frame,
                points[on_robot],
                None if frame.colors is None else frame.colors[cluster],
            )
        return fits[key]

    def _absorb(self, found, left, clusters, bodies, cues, points, heights, chroma, bright) -> None:
        """A left-over cluster next to a found object, of its colour, that the object's size still
        has room for, joins it (a tap's spout, cut from its column by the voxel grid). Its colour:
        the model's, or the one the object shows in this picture (tinted lights move both)."""
        cfg = self.config
        shown = {n: np.median(chroma[i][bright[i]], axis=0) for n, i in found.items() if bright[i].any()}
        for j in left:
            c = clusters[j]
            piece = np.median(chroma[c][bright[c]], axis=0) if bright[c].any() else None
            best, owner = 0.0, None
            for name, index in found.items():
                as_shown = piece is not None and name in shown and np.linalg.norm(piece - shown[name]) < cfg.color_sigma
                if not as_shown and colour_score(chroma[c], bright[c], cues[name], cfg.color_sigma, 0.0) < 0.5:
                    continue
                gap, _ = cKDTree(points[index]).query(points[c], k=1)
                if gap.min() > max(3 * cfg.cluster_cell, 0.3 * cues[name].diameter):  # the size check bounds it
                    continue
                joined = np.concatenate([index, c])
                fit = size_score(
                    cluster_extents(points[joined], heights[joined]),
                    cues[name].extents,
                    cfg.size_tolerance,
                    cfg.model_scales,
                )
                if fit > 0.5 and fit > best:
                    best, owner = fit, name
            if owner is not None:
                found[owner] = np.concatenate([found[owner], c])

    def _shape_fit(
        self, points: np.ndarray, mesh: Mesh, frame: CameraFrame, robot_points: np.ndarray, colors: np.ndarray | None
    ) -> float:
        """How well the model's shape explains the cluster: a registration's fitness x coverage x
        (1 - violation) (colour left to the colour cue)."""
        estimate = self._registration_estimator().register(points, mesh, frame.info, None, colors, robot_points)
        info = estimate.info
        if "failure" in info:
            return 0.0
        return float(info["fitness"] * info["coverage"] * (1.0 - info["violation"]))

    def _reclaim(self, found, band, points, chroma, bright, table_chroma) -> dict[str, np.ndarray]:
        """Table-band points at an object's foot that look like the object rather than the table."""
        cfg = self.config
        if not found or not len(band):
            return found
        out = {}
        for name, index in found.items():
            if not len(index):
                out[name] = index
                continue
            own_points = points[index]
            lo, hi = own_points.min(axis=0) - cfg.reclaim_distance, own_points.max(axis=0) + cfg.reclaim_distance
            near = band[np.all((points[band] >= lo) & (points[band] <= hi), axis=1)]
            if len(near):
                d, _ = cKDTree(own_points).query(points[near], k=1, distance_upper_bound=cfg.reclaim_distance)
                near = near[np.isfinite(d)]
            if len(near) and table_chroma is not None and bright[index].any():
                own = np.median(chroma[index][bright[index]], axis=0)
                closer = np.linalg.norm(chroma[near] - own, axis=1) < np.linalg.norm(
                    chroma[near] - table_chroma, axis=1
                )
                near = near[closer & bright[near]]
            out[name] = np.unique(np.concatenate([index, near])) if len(near) else index
        return out

    def _markers(self, task, band, found, points, chroma, bright, table_chroma) -> dict[str, np.ndarray]:
        """Each marker: the largest patch of table points whose colour is not the table's
        (largest first, one per marker), with every table point inside its outline."""
        cfg = self.config
        markers = list(task.markers)
        if not markers or not len(band) or table_chroma is None:
            return {}
        lit = band[bright[band]]
        sample = chroma[lit[:: max(1, len(lit) // 5000)]]
        # the table's colours: its median's and any other taking a large share of it (a check pattern)
        bins, counts = np.unique(np.round(sample / _TABLE_BIN).astype(np.int64), axis=0, return_counts=True)
        table_colours = np.vstack([table_chroma[None], bins[counts > _TABLE_SHARE * len(sample)] * _TABLE_BIN])
        distance = np.min(np.linalg.norm(chroma[lit][:, None] - table_colours[None], axis=2), axis=1)
        off = lit[distance > 2 * cfg.color_sigma]
        taken = np.concatenate(list(found.values())) if found else np.zeros(0, int)
        off = np.setdiff1d(off, taken)
        if len(off) < cfg.marker_min_points:
            return {}
        blobs = [off[b] for b in voxel_clusters(points[off], cfg.cluster_cell, cfg.marker_min_points)]
        out = {}
        blobs = [b for b in blobs if np.max(np.ptp(points[b, :2], axis=0)) <= _MARKER_SPAN]
        for marker, blob in zip(markers, blobs):
            xy = points[blob, :2]
            if len(np.unique(np.round(xy, 4), axis=0)) < 4:
                out[marker] = blob
                continue
            try:
                hull = Delaunay(xy)
            except QhullError:  # flat (collinear) blob: its own points
                out[marker] = blob
                continue
            lo, hi = xy.min(axis=0), xy.max(axis=0)
            box = band[np.all((points[band, :2] >= lo) & (points[band, :2] <= hi), axis=1)]
            inside = box[hull.find_simplex(points[box, :2]) >= 0]
            out[marker] = np.union1d(blob, np.setdiff1d(inside, taken))
        return out

    def _carry(self, task, found, points, colors, robot) -> tuple[dict, dict | None]:
        """Clouds and colours; an object held at the last picture and not found now is carried
        with the TCP. Remembers each object's points for the next picture."""
        tcp = robot.tcp_pose.matrix
        clouds: dict[str, np.ndarray] = {}
        out_colors: dict[str, np.ndarray] | None = None if colors is None else {}
        for name in task.objects:
            if name in found:
                cloud = points[found[name]]
                col = None if colors is None else colors[found[name]]
            elif name in self._last and self._last[name][2] and robot.gripper_closed:
                previous, previous_tcp, _ = self._last[name]
                moved = tcp @ np.linalg.inv(previous_tcp)
                cloud = previous @ moved[:3, :3].T + moved[:3, 3]
                col = None if colors is None else self._last_colors.get(name)
            else:
                cloud = np.zeros((0, 3))
                col = None if colors is None else np.zeros((0, 3), np.uint8)
            clouds[name] = cloud
            if out_colors is not None:
                out_colors[name] = (
                    col if col is not None and len(col) == len(cloud) else np.zeros((len(cloud), 3), np.uint8)
                )
        self._last_colors = {} if out_colors is None else dict(out_colors)
        for name, cloud in clouds.items():
            held = bool(
                robot.gripper_closed
                and len(cloud)
                and np.min(np.linalg.norm(cloud - tcp[:3, 3], axis=1)) < self.config.hold_distance
            )
            self._last[name] = (cloud, tcp, held)
        return clouds, out_colors


__all__ = ["ModelSearchGrounding"]
