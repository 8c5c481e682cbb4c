"""Cutting a cluster of points too large for any one object by the models that would fit inside
it (`ModelSearchGrounding`'s step after the colour split): several objects of one colour, or a
jointed part and its anchor, fitted as their articulated model (`articulated`)."""

from __future__ import annotations

import numpy as np

from foci_core.geometry.se3 import Pose
from foci_core.types import PoseEstimate

from .articulated import fit_articulated
from .search import cluster_extents, colour_score, size_score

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
        pieces: set[int] = set()  # clusters that joined a jointed pair's before its fit
        for i, c in enumerate(clusters):
            if i in pieces:
                continue
            extents = cluster_extents(points[c], heights[c])
            fits = [size_score(extents, cues[n].extents, cfg.size_tolerance, cfg.model_scales) for n in bodies]
            if max(fits, default=1.0) > 0.3 or len(c) < 2 * cfg.min_cluster_points:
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
                joined = [(p, a) for p, a in pairs if fits_inside(a) and p not in claimed and a not in claimed]
                fitted = []
                if joined:
                    others = [n for n in bodies if n not in joined[0]]
                    near = self._pieces_near(i, clusters, points, heights, cues, others)
                    with_pieces = np.concatenate([c] + [clusters[k] for k in near])
                    fitted = self._jointed_cut(with_pieces, *joined[0], points, frame, models, on_robot)
                    if fitted:
                        c = with_pieces
                        pieces.update(near)
                        out = [(k, part) for k, part in out if k not in pieces]
            if not fitted:
                out.append((i, c))
                continue
            # Each point to the posed model nearest it, all fits at once: a drawer's front lies
            # on the drawer, a few millimetres from its cabinet's rim, which took it while alone.
            distance = np.stack(
                [self._model_distance(points[c], models[name], estimate.pose) for name, estimate in fitted]
            )
            nearest = np.argmin(distance, axis=0)
            near = (
                distance[nearest, np.arange(len(c))]
                < np.array([1.5 * self._registration_estimator().model(models[name]).voxel for name, _ in fitted])[
                    nearest
                ]
            )
            if jointed:  # the pair's own fit names them, and the whole cluster is theirs
                for k, (name, estimate) in enumerate(fitted):
                    claimed[name], posed[name] = c[nearest == k], estimate.pose
                continue
            parts = [c[near & (nearest == k)] for k in range(len(fitted))] + [c[~near]]
            out.extend((i, part) for part in parts if len(part))
        return self._onto_posed([part for _, part in out], claimed, posed, points, models), claimed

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

    def _jointed_cut(self, cluster, part, anchor, points, frame, models, on_robot) -> list:
        """(name, estimate) of a jointed part and its anchor in one cluster: fitted as their
        articulated model where the part's model gives its joint on the anchor
        (`articulated.fit_articulated`), else registered in turn, anchor first."""
        joint = models[part].joint
        if joint is None or joint.parent != anchor:
            return self._cut(cluster, [anchor, part], points, frame, models, on_robot, by_cover=False)

        def register(cloud, mesh):
            estimate, _ = self._fit_points(cloud, mesh, frame, points[on_robot])
            if estimate is None:
                return None
            return estimate.info["coverage"] * (1.0 - estimate.info["violation"]), estimate.pose

        fit = fit_articulated(points[cluster], models[anchor], models[part], joint, register, self._model_distance)
        if fit is None or fit[2] < _SHAPE_SPLIT_COVER:
            return []
        pose, value, cover = fit
        info = {"coverage": cover, "violation": 0.0, "joint_value": value}
        return [
            (anchor, PoseEstimate(pose, cover, info)),
            (part, PoseEstimate(pose @ joint.child_in_parent(value), cover, info)),
        ]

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
