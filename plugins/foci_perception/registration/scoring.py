"""How good a pose is: fitness (share of observed points on the posed mesh), coverage (share of
the surface the camera would see that was observed), 1 - violation (share of observed points
the camera saw through where the pose puts solid matter) and, with colours, colour agreement;
minus a small RMSE term that breaks ties. Surface behind the robot's arm is not expected, so the
score does not punish a right pose for it; how much of the surface the arm hides is kept beside
it (`unhidden`), for the confidence: a pose fitted to what the hand leaves in view may fit well
and still be poorly pinned down."""

from __future__ import annotations

import numpy as np

from .hypotheses import Hypothesis
from .levels import Level, require_open3d
from .visibility import View, first_hits

SCORE_POINTS = 400  # at most about this many observed / model points per score


def score(
    hypotheses: list[Hypothesis],
    scene: Level,
    model: Level,
    raycaster,
    view: View | None,
    gap: float,
    inlier_distance: float,
    thin: bool = True,
) -> None:
    """Fitness, coverage (model points the camera would see that have an observed point within
    max(inlier distance, `gap`)), violation and RMSE of each hypothesis, and its score; all
    hypotheses in one ray-casting call each. `inlier_distance` is in model voxels."""
    o3d = require_open3d()
    threshold = inlier_distance * model.voxel
    transforms = np.stack([h.transform for h in hypotheses])
    rot, trans = transforms[:, :3, :3], transforms[:, :3, 3]
    rot_t = np.swapaxes(rot, 1, 2)
    k = len(hypotheses)
    # Evenly thinned samples judge a pose as well as all points and keep many poses cheap.
    stride = (lambda n: max(1, n // SCORE_POINTS)) if thin else (lambda n: 1)
    observed = scene.points[:: stride(len(scene.points))]
    surface = model.points[:: stride(len(model.points))]

    local = observed[None] @ rot_t + trans[:, None]
    dist = raycaster.compute_distance(o3d.core.Tensor(local.reshape(-1, 3).astype(np.float32)))
    dist = dist.numpy().astype(np.float64).reshape(k, -1)
    inside = dist < threshold
    fitness = inside.mean(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        rmse = np.sqrt(np.sum(np.where(inside, dist**2, 0.0), axis=1) / inside.sum(axis=1))
    coverage, violation, unhidden = np.ones(k), np.zeros(k), np.ones(k)
    if view is not None:
        # Ray casting against the mesh in its own frame, from the camera placed by each
        # hypothesis: the camera must see the model points it would see (coverage), and must
        # not have seen any observed point through the posed mesh (violation).
        eyes = (rot @ view.position[:, None])[..., 0] + trans
        distance, first = first_hits(raycaster, eyes, np.broadcast_to(surface, (k,) + surface.shape))
        visible = first >= distance - 0.5 * model.voxel
        world = (surface[None] - trans[:, None]) @ rot  # R^T (p - t), row-wise
        expected = visible & view.can_see(world.reshape(-1, 3)).reshape(k, -1)
        near, _ = scene.tree.query(world.reshape(-1, 3), k=1, distance_upper_bound=max(threshold, gap))
        covered = expected & np.isfinite(near).reshape(k, -1)
        coverage = covered.sum(axis=1) / np.maximum(expected.sum(axis=1), 1)
        coverage[expected.sum(axis=1) == 0] = 0.0
        if view.hides_robot:
            past_robot = visible & view.can_see(world.reshape(-1, 3), past_robot=True).reshape(k, -1)
            unhidden = expected.sum(axis=1) / np.maximum(past_robot.sum(axis=1), 1)
        distance, first = first_hits(raycaster, eyes, local)
        violation = np.mean(first < distance - max(threshold, 0.003), axis=1)
    color = None
    if scene.labels is not None and model.labels is not None:
        # Colour agreement over the inliers whose colour was classified: a pose with the
        # right shape but head and tail swapped matches the geometry and not the colours.
        seen = scene.labels[:: stride(len(scene.points))]
        _, nearest = model.tree.query(local.reshape(-1, 3), k=1)
        expected_label = model.labels[nearest].reshape(k, -1)
        voters = inside & (seen >= 0)[None] & (expected_label >= 0)
        agree = np.sum(voters & (expected_label == seen[None]), axis=1)
        votes = voters.sum(axis=1)
        color = np.where(votes > 0, agree / np.maximum(votes, 1), 1.0)  # no vote: no verdict
        voted = votes / np.maximum(inside.sum(axis=1), 1)
    for i, h in enumerate(hypotheses):
        h.fitness, h.coverage, h.violation = float(fitness[i]), float(coverage[i]), float(violation[i])
        h.unhidden = float(unhidden[i])
        h.rmse = float(rmse[i]) if np.isfinite(rmse[i]) else np.inf
        rmse_term = h.rmse / threshold if np.isfinite(h.rmse) else 1.0
        h.score = h.fitness * h.coverage * (1.0 - h.violation) - 0.05 * rmse_term
        if color is not None:
            h.color, h.voted = float(color[i]), float(voted[i])
            h.score = h.fitness * h.coverage * (1.0 - h.violation) * h.color - 0.05 * rmse_term
