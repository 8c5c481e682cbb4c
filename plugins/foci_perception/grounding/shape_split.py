"""Cutting a cluster of points too large for any one object by the models that would fit inside
it (`ModelSearchGrounding`'s step after the colour split): several objects of one colour, or a
jointed part and its anchor, fitted as their articulated model (`articulated`)."""

from __future__ import annotations

import numpy as np

from foci_core.geometry.se3 import Pose
from foci_core.types import Mesh, PoseEstimate

from ..registration.scale import scaled_mesh
from .articulated import fit_articulated, joined
from .search import best_scale, cluster_extents, colour_score, size_score

_SHAPE_SPLIT_CANDIDATES = 3  # models tried on a cluster too large for any one
_SHAPE_SPLIT_COVER = 0.4  # a model covering less of what it would show does not cut a cluster
PIECE_GAP = 0.05  # m: a small cluster this near a jointed pair's is fitted with it


class ShapeSplit:
    """What `ModelSearchGrounding` cuts with: its `config`, `_fit_points`, `_model_distance` and
    `_registration_estimator`."""

    def _split_by_shape(
        self, clusters, task, bodies, cues, points, heights, chroma, bright, frame, models, on_robot
    ) -> tuple[list[np.ndarray], dict[str, np.ndarray]]:
        """(clusters, object -> points it claims). A cluster too large for any one object is cut by
        the models that would fit inside it: several objects of its colour (two cubes of one colour
        stacked), cut into clusters that the scores then assign, or a jointed part and its anchor
        whatever their colours (a drawer flush in its cabinet, both repainted), which their fit
        claims. Each model is registered in turn on what is left (a jointed pair as one
        articulated model), then every point goes to the posed model nearest it."""
        cfg = self.config
        smallest = 1.0 if cfg.model_scales is None else cfg.model_scales[0]
        pairs = [(part, anchor) for part, anchor in task.jointed_pairs() if part in bodies and anchor in bodies]
        out: list[tuple[int, np.ndarray]] = []  # (the cluster it came from, points)
        claimed: dict[str, np.ndarray] = {}
        posed: dict[str, Pose] = {}
        shapes: dict[str, Mesh] = {}  # the models as fitted (scaled, where other sizes are allowed)
        pieces: set[int] = set()  # clusters that joined a jointed pair's before its fit
        for i, c in enumerate(clusters):
            if i in pieces:
                continue
            extents = cluster_extents(points[c], heights[c])
            fits = [size_score(extents, cues[n].extents, cfg.size_tolerance, cfg.model_scales) for n in bodies]
            one_fits = max(fits, default=1.0) > 0.3
            if len(c) < 2 * cfg.min_cluster_points or (
                one_fits and not self._may_be_pair(c, extents, pairs, claimed, bodies, cues, chroma, bright, models)
            ):
                out.append((i, c))
                continue

            def fits_inside(name: str, extents=extents) -> bool:
                return bool(np.all(smallest * cues[name].extents <= extents + cfg.size_tolerance))

            # Models of its colour: one colour does not tell them apart. Where the colours differ
            # from every model (a repainted object) a fit alone chooses badly (a drawer's box fits
            # its cabinet's outside), so only a jointed pair is tried there, anchor first.
            alike = {n: colour_score(chroma[c], bright[c], cues[n], cfg.color_sigma, 0.0) for n in bodies}
            inside = [n for n in bodies if fits_inside(n) and alike[n] > 0.5]
            jointed = len(inside) < 2
            if not jointed:
                fitted = self._cut(
                    c,
                    sorted(inside, key=lambda n: -alike[n])[:_SHAPE_SPLIT_CANDIDATES],
                    points,
                    frame,
                    models,
                    on_robot,
                    by_cover=True,
                )
            else:
                free = [(p, a) for p, a in pairs if fits_inside(a) and p not in claimed and a not in claimed]
                fitted = []
                if free:
                    others = [n for n in bodies if n not in free[0]]
                    near = self._pieces_near(i, clusters, points, heights, cues, others)
                    with_pieces = np.concatenate([c] + [clusters[k] for k in near])
                    fitted, fitted_shapes = self._jointed_cut(
                        with_pieces, *free[0], extents, points, frame, models, on_robot
                    )
                    shapes.update(fitted_shapes)
                    if fitted:
                        c = with_pieces
                        pieces.update(near)
                        out = [(k, part) for k, part in out if k not in pieces]
            if not fitted:
                out.append((i, c))
                continue
            # Each point to the posed model nearest it, all fits at once: a drawer's front lies
            # on the drawer, a few millimetres from its cabinet's rim, which took it while alone.
            meshes = {name: shapes.get(name, models[name]) for name, _ in fitted}
            distance = np.stack(
                [self._model_distance(points[c], meshes[name], estimate.pose) for name, estimate in fitted]
            )
            nearest = np.argmin(distance, axis=0)
            near = (
                distance[nearest, np.arange(len(c))]
                < np.array([1.5 * self._registration_estimator().model(meshes[name]).voxel for name, _ in fitted])[
                    nearest
                ]
            )
            if jointed and not all(np.any(nearest == k) for k in range(len(fitted))):
                out.append((i, c))  # a fit that leaves one of the two no point is not theirs
                continue
            if jointed:  # the pair's own fit names them, and the whole cluster is theirs
                for k, (name, estimate) in enumerate(fitted):
                    claimed[name], posed[name] = c[nearest == k], estimate.pose
                continue
            parts = [c[near & (nearest == k)] for k in range(len(fitted))] + [c[~near]]
            out.extend((i, part) for part in parts if len(part))
        posed_models = {name: shapes.get(name, models[name]) for name in posed}
        return self._onto_posed([part for _, part in out], claimed, posed, points, posed_models), claimed

    def _may_be_pair(self, cluster, extents, pairs, claimed, bodies, cues, chroma, bright, models) -> bool:
        """Whether a cluster that one model fits by size may still be a jointed pair: with other
        sizes allowed (`model_scales`), a drawer flush in its cabinet fits a larger cabinet. So
        where its colours are no model's (both repainted) and a free pair's joined model fits it
        by size, the pair's fit is tried first."""
        cfg = self.config
        if cfg.model_scales is None or not bright[cluster].any():
            return False
        if any(colour_score(chroma[cluster], bright[cluster], cues[n], cfg.color_sigma, 0.0) > 0.5 for n in bodies):
            return False
        for part, anchor in pairs:
            joint = models[part].joint
            if joint is None or joint.parent != anchor or part in claimed or anchor in claimed:
                continue
            pair = self._joined_extents(part, anchor, models)
            if size_score(extents, pair, cfg.size_tolerance, cfg.model_scales) > 0.3:
                return True
        return False

    def _joined_extents(self, part, anchor, models) -> np.ndarray:
        """(3,) ascending extents of the pair's joined model at its joint's mid value."""
        joint = models[part].joint
        low, high = joint.span()
        vertices = np.asarray(joined(models[anchor], models[part], joint, 0.5 * (low + high)).vertices)
        return np.sort(np.ptp(vertices, axis=0))

    def _pair_scale(self, extents, part, anchor, models) -> float:
        """The size of the pair, as times its models', that fits the cluster's extents best (1
        where the models' own sizes are assumed)."""
        cfg = self.config
        if cfg.model_scales is None:
            return 1.0
        return best_scale(extents, self._joined_extents(part, anchor, models), cfg.size_tolerance, cfg.model_scales)

    def _pieces_near(self, i, clusters, points, heights, cues, others) -> list[int]:
        """The clusters within PIECE_GAP of cluster `i`, a third its size or less, that no model
        of `others` (the objects not being fitted to it) fits by size: pieces of it that the voxel
        grid or an occlusion cut off (a tap's spout, 3 cm beyond its column's seen edge)."""
        from scipy.spatial import cKDTree

        cfg = self.config
        tree = cKDTree(points[clusters[i]])
        near = []
        for k, other in enumerate(clusters):
            if k == i or len(other) * 3 > len(clusters[i]):
                continue
            extents = cluster_extents(points[other], heights[other])
            scores = (size_score(extents, cues[n].extents, cfg.size_tolerance, cfg.model_scales) for n in others)
            if max(scores, default=0.0) > 0.5:
                continue
            gap, _ = tree.query(points[other], k=1, distance_upper_bound=PIECE_GAP)
            if np.isfinite(gap).any():
                near.append(k)
        return near

    def _onto_posed(self, clusters, claimed, posed, points, models) -> list[np.ndarray]:
        """The clusters left after the claims, less those lying on a claiming model where its fit
        posed it (a tap's spout, cut from its column by the voxel grid and painted another
        colour), which join that model's claim."""
        if not posed:
            return clusters
        names = list(posed)
        reach = np.array([1.5 * self._registration_estimator().model(models[n]).voxel for n in names])
        left = []
        for c in clusters:
            off = np.array([np.median(self._model_distance(points[c], models[n], posed[n])) for n in names])
            k = int(np.argmin(off))
            if off[k] < reach[k]:
                claimed[names[k]] = np.concatenate([claimed[names[k]], c])
            else:
                left.append(c)
        return left

    def _jointed_cut(self, cluster, part, anchor, extents, points, frame, models, on_robot) -> tuple[list, dict]:
        """([(name, estimate)], the models as fitted) of a jointed part and its anchor in one
        cluster: fitted as their articulated model where the part's model gives its joint on the
        anchor (`articulated.fit_articulated`), at the pair's size that fits the cluster's
        `extents` where other sizes are allowed; else registered in turn, anchor first."""
        joint = models[part].joint
        if joint is None or joint.parent != anchor:
            return self._cut(cluster, [anchor, part], points, frame, models, on_robot, by_cover=False), {}
        scale = self._pair_scale(extents, part, anchor, models)
        shapes = {anchor: models[anchor], part: models[part]}
        if scale != 1.0:
            shapes = {name: scaled_mesh(mesh, scale) for name, mesh in shapes.items()}
            joint = joint.scaled(scale)

        def register(cloud, mesh):
            estimate, _ = self._fit_points(cloud, mesh, frame, points[on_robot])
            if estimate is None:
                return None
            return estimate.info["coverage"] * (1.0 - estimate.info["violation"]), estimate.pose

        fit = fit_articulated(points[cluster], shapes[anchor], shapes[part], joint, register, self._model_distance)
        if fit is None or fit[2] < _SHAPE_SPLIT_COVER:
            return [], {}
        pose, value, cover = fit
        info = {"coverage": cover, "violation": 0.0, "joint_value": value, "scale": scale}
        fitted = [
            (anchor, PoseEstimate(pose, cover, info)),
            (part, PoseEstimate(pose @ joint.child_in_parent(value), cover, info)),
        ]
        return fitted, shapes

    def _cut(self, cluster, candidates, points, frame, models, on_robot, by_cover: bool) -> list:
        """(name, estimate) of the models registered in turn on what the ones before left of
        `cluster`: the model whose fit covers most first (`by_cover`), or in the order given."""
        cfg = self.config
        remaining, fitted = cluster, []
        while candidates and len(remaining) >= cfg.min_cluster_points:
            best = None
            for name in candidates if by_cover else candidates[:1]:
                estimate, on_model = self._fit_points(points[remaining], models[name], frame, points[on_robot])
                if estimate is None:
                    continue
                cover = estimate.info["coverage"] * (1.0 - estimate.info["violation"])
                if best is None or cover > best[0]:
                    best = (cover, name, estimate, on_model)
            if best is None or best[0] < _SHAPE_SPLIT_COVER or not best[3].any():
                break
            fitted.append((best[1], best[2]))
            candidates = [n for n in candidates if n != best[1]]
            remaining = remaining[~best[3]]
        return fitted
