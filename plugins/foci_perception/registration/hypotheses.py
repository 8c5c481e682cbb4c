"""Where a registration starts: poses of the model in the scene (as model_from_world 4x4
transforms), from a spread of rotations at the observed centroid, from model faces laid onto
observed planes, from RANSAC or Fast Global Registration over FPFH matches, and the turns of a
pose that map the model's bounding box onto itself."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from foci_core.geometry.se3 import Pose, quat_to_matrix, rotation_angle

from .icp import kabsch
from .levels import Level, require_open3d
from .model import Model
from .planes import scene_planes


@dataclass
class Hypothesis:
    transform: np.ndarray  # model_from_world (4, 4)
    origin: str
    score: float = -np.inf
    fitness: float = 0.0
    coverage: float = 0.0
    rmse: float = np.inf
    violation: float = 0.0  # share of observed points behind the posed model's visible surface
    color: float = 1.0  # share of colour-classified observed inliers agreeing with the model
    voted: float = 0.0  # share of the observed inliers whose colour was classified (the votes)
    unhidden: float = 1.0  # share of the surface the camera would see past the arm that the arm leaves in view


def super_fibonacci_rotations(count: int) -> np.ndarray:
    """`count` rotations spread evenly over SO(3) (the super-Fibonacci spiral of Alexa, 2022)."""
    phi, psi = np.sqrt(2.0), 1.533751168755204288118041
    s = np.arange(count) + 0.5
    r, big_r = np.sqrt(s / count), np.sqrt(1.0 - s / count)
    alpha, beta = 2 * np.pi * s / phi, 2 * np.pi * s / psi
    q = np.stack([r * np.sin(alpha), r * np.cos(alpha), big_r * np.sin(beta), big_r * np.cos(beta)], axis=1)
    return quat_to_matrix(q, "wxyz")


def grid_hypotheses(scene: np.ndarray, model: Model, camera: np.ndarray | None, count: int) -> list[Hypothesis]:
    """`count` rotations spread over SO(3); each placed so that the centroid of its camera-facing
    model surface lands on the observed centroid."""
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
        out.append(Hypothesis(obj.inv().matrix, "grid"))
    return out


def plane_hypotheses(scene: Level, model: Model, keep: int = 12) -> list[Hypothesis]:
    """Poses laying a large planar model face onto a dominant observed plane, in the four
    quarter turns that line up their principal axes. Of an object mostly hidden (a drawer
    inside its cabinet) one face may be all that is seen: features and centroid-placed
    rotations then miss, while the face pins down all but these few turns."""
    out = []
    if not model.faces:
        return out
    for plane in scene_planes(scene):
        for face in model.faces:
            for turn in range(4):
                axis = plane.axis if turn % 2 == 0 else np.cross(plane.normal, plane.axis)
                axis = axis if turn < 2 else -axis
                # A face smaller than what was seen of it cannot be that face.
                seen = plane.extent if turn % 2 == 0 else plane.extent[::-1]
                if np.any(seen > face.extent + 2 * model.voxel):
                    continue
                world = np.stack([axis, np.cross(plane.normal, axis), plane.normal], axis=1)
                local = np.stack([face.axis, np.cross(face.normal, face.axis), face.normal], axis=1)
                rot = world @ local.T
                obj = Pose.from_rt(rot, plane.centre - rot @ face.centre)
                out.append(Hypothesis(obj.inv().matrix, "plane"))
    if len(out) > keep:
        # Only the few that already put most observed points near the surface go on.
        sample = scene.points[:: max(1, len(scene.points) // 200)]
        transforms = np.stack([h.transform for h in out])
        moved = sample[None] @ np.swapaxes(transforms[:, :3, :3], 1, 2) + transforms[:, None, :3, 3]
        index, inside = model.grid.query(moved)
        near = inside & (np.sum((model.coarse.points[index] - moved) ** 2, axis=2) < (2 * model.voxel) ** 2)
        order = np.argsort(-near.mean(axis=1), kind="stable")
        out = [out[i] for i in order[:keep]]
    return out


def envelope_turns(seeds: list[Hypothesis], model: Model) -> list[Hypothesis]:
    """Each seed turned about the model's box centre by every envelope rotation (unscored)."""
    out = []
    for h in seeds:
        for g in model.envelope:
            if np.allclose(g, np.eye(3)):
                continue
            turn = np.eye(4)
            turn[:3, :3], turn[:3, 3] = g, model.centre - g @ model.centre
            out.append(Hypothesis(turn @ h.transform, h.origin + "+envelope"))
    return out


def same_pose(a: np.ndarray, b: np.ndarray, voxel: float) -> bool:
    rel = np.linalg.inv(a) @ b
    return bool(np.linalg.norm(rel[:3, 3]) < 2 * voxel and rotation_angle(rel[:3, :3]) < np.radians(10))


def distinct_best(hypotheses: list[Hypothesis], count: int, voxel: float) -> list[Hypothesis]:
    """The `count` best-scoring hypotheses, no two of them the same pose."""
    out: list[Hypothesis] = []
    for h in sorted(hypotheses, key=lambda h: -h.score):
        if len(out) >= count:
            break
        if all(not same_pose(h.transform, o.transform, voxel) for o in out):
            out.append(h)
    return out


def ransac(
    scene: np.ndarray, scene_features: np.ndarray, model: Model, rng: np.random.Generator, iterations: int, keep: int
) -> list[Hypothesis]:
    """Seeded RANSAC over nearest-feature matches: triples passing an edge-length check give
    Kabsch transforms, ranked by how many matches they bring within 2 voxels; the `keep` best
    distinct ones."""
    _, match = cKDTree(model.features).query(scene_features, k=1)
    src, dst = scene, model.fine.points[match]
    threshold = 2.0 * model.voxel
    kept_t, kept_n = [], []
    batch = 2000
    for start in range(0, iterations, batch):
        b = min(batch, iterations - start)
        idx = rng.integers(len(src), size=(b, 3))
        s, d = src[idx], dst[idx]
        edges_s = np.linalg.norm(s - np.roll(s, 1, axis=1), axis=2)
        edges_d = np.linalg.norm(d - np.roll(d, 1, axis=1), axis=2)
        ok = np.all((edges_s > model.voxel) & (edges_d > 0.9 * edges_s) & (edges_s > 0.9 * edges_d), axis=1)
        if not ok.any():
            continue
        transforms = kabsch(s[ok], d[ok])
        moved = np.einsum("bij,nj->bni", transforms[:, :3, :3], src) + transforms[:, None, :3, 3]
        inliers = np.sum(np.linalg.norm(moved - dst[None], axis=2) < threshold, axis=1)
        kept_t.append(transforms)
        kept_n.append(inliers)
    if not kept_t:
        return []
    transforms, inliers = np.concatenate(kept_t), np.concatenate(kept_n)
    order = np.argsort(-inliers, kind="stable")
    out: list[Hypothesis] = []
    for i in order:
        if inliers[i] < 3 or len(out) >= keep:
            break
        if all(not same_pose(transforms[i], h.transform, model.voxel) for h in out):
            out.append(Hypothesis(transforms[i], "ransac"))
    return out


def fgr(scene_cloud, scene_features: np.ndarray, model: Model) -> Hypothesis:
    """open3d's Fast Global Registration over the FPFH matches."""
    reg = require_open3d().pipelines.registration

    def feature(data):
        f = reg.Feature()
        f.data = np.ascontiguousarray(data.T)
        return f

    result = reg.registration_fgr_based_on_feature_matching(
        scene_cloud,
        model.fine.cloud,
        feature(scene_features),
        feature(model.features),
        reg.FastGlobalRegistrationOption(maximum_correspondence_distance=2 * model.voxel),
    )
    return Hypothesis(np.asarray(result.transformation).copy(), "fgr")
