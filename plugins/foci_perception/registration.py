"""Model-based 6-DoF pose from a single-view partial cloud: the classical stand-in for the paper's
FoundationPose (which needs network weights that cannot be loaded here).

Pipeline, per object: the mesh surface is sampled once (cached; faces hidden inside overlapping
parts dropped) and both clouds are voxelised at the same size. Hypotheses: our own seeded RANSAC
over FPFH feature matches (reproducible), optionally Fast Global Registration, and a fixed spread
of rotations placed at the observed centroid (small objects give few, weak features). All of them
get a batched point-to-plane ICP on a coarse level and are scored; the best are also tried turned
by the rotations of their bounding box (a box with a hole looks like a cube but for the hole);
the best few are refined (point-to-plane ICP whose matches must agree in normal direction, or
open3d's Generalized ICP, then a point-to-plane pass kept where it scores clearly better) and
scored again. Plane hypotheses lay each large planar face of the model onto the dominant observed
planes in four quarter turns: of a mostly hidden object (a drawer inside its cabinet) one face
may be all that is seen, and the other hypotheses then never come near. Among refined poses that
score within a small margin, the most upright wins (a view that cannot tell them apart).

The score multiplies *fitness* (share of observed points on the mesh), *coverage* (share of the
mesh surface the camera would see, inside the image and not behind other observed objects, that
was observed) and 1 - *violation* (share of observed points the camera saw through where the pose
puts solid matter). Fitness alone cannot tell a small face slid over a large one from the right
pose; coverage and violation can. When the observation has point colours and the mesh vertex
colours of at least two distinguishable hues, the score is also multiplied by *colour agreement*
(share of observed inliers whose chromaticity class matches the nearest model point's): a peg is
geometrically a square prism, only its colours tell head from tail. `confidence` is that product.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from foci_core.errors import EnvironmentProblem, FociError, PluginError
from foci_core.interfaces import PoseEstimator
from foci_core.se3 import Pose, axis_angle_to_matrix, quat_to_matrix, rotation_angle
from foci_core.types import GRIPPER, CameraInfo, Mesh, Observation, PoseEstimate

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
    if hasattr(o3d.utility, "set_max_threads"):
        # open3d's ICP sums its normal equations over TBB threads in whatever order they finish,
        # so the same clouds gave poses a few ULP apart from one call to the next; on one thread
        # an estimate is bit-reproducible, at no measurable cost (25 estimates: 13.0 s vs 12.2 s)
        o3d.utility.set_max_threads(1)
    return o3d


def super_fibonacci_rotations(count: int) -> np.ndarray:
    """`count` rotations spread evenly over SO(3) (the super-Fibonacci spiral of Alexa, 2022)."""
    phi, psi = np.sqrt(2.0), 1.533751168755204288118041
    s = np.arange(count) + 0.5
    r, big_r = np.sqrt(s / count), np.sqrt(1.0 - s / count)
    alpha, beta = 2 * np.pi * s / phi, 2 * np.pi * s / psi
    q = np.stack([r * np.sin(alpha), r * np.cos(alpha), big_r * np.sin(beta), big_r * np.cos(beta)], axis=1)
    return quat_to_matrix(q, "wxyz")


# ---------------------------------------------------------------------- colour
_DARK = 0.02  # linear-light R+G+B below which a pixel's chromaticity is mostly noise
_SAME_HUE = 0.06  # chromaticity distance within which two model colours count as one
_MATCH = 0.15  # farthest an observed chromaticity may lie from its palette colour


def chromaticity(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """((N, 2) r, g chromaticity in linear light, (N,) bool bright enough) of uint8 sRGB colours.
    Shading scales all three linear channels alike, so r/(r+g+b), g/(r+g+b) stay put where
    plain RGB distances would not."""
    c = np.asarray(rgb, dtype=np.float64).reshape(-1, 3) / 255.0
    linear = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    total = linear.sum(axis=1)
    return linear[:, :2] / np.maximum(total, 1e-9)[:, None], total > _DARK


def color_palette(vertex_colors: np.ndarray | None) -> np.ndarray | None:
    """Distinct chromaticities among a mesh's vertex colours (greedy merge within _SAME_HUE);
    None unless there are at least two, since one colour cannot tell poses apart."""
    if vertex_colors is None or len(vertex_colors) == 0:
        return None
    chroma, _ = chromaticity(np.unique(np.asarray(vertex_colors, np.uint8).reshape(-1, 3), axis=0))
    palette: list[np.ndarray] = []
    for c in chroma:
        if all(np.linalg.norm(c - p) > _SAME_HUE for p in palette):
            palette.append(c)
    return np.array(palette) if len(palette) >= 2 else None


def classify_colors(rgb: np.ndarray, palette: np.ndarray) -> np.ndarray:
    """(N,) index of the nearest palette chromaticity per colour; -1 where too dark or too far
    from every palette colour (a highlight, a shadow): such points do not vote."""
    chroma, bright = chromaticity(rgb)
    distance = np.linalg.norm(chroma[:, None] - palette[None], axis=2)
    labels = np.argmin(distance, axis=1)
    return np.where(bright & (distance[np.arange(len(labels)), labels] < _MATCH), labels, -1)


def _surface_labels(raycaster, mesh: Mesh, palette: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Palette index of each model-frame point: the colour with the largest summed barycentric
    weight over the vertices of the nearest face. (The nearest vertex alone would be wrong on a
    long face spanning two colours: a prism's side face, whose corners are half head, half tail.)"""
    o3d = _open3d()
    hit = raycaster.compute_closest_points(o3d.core.Tensor(np.asarray(points, dtype=np.float32)))
    faces = np.asarray(mesh.faces, dtype=np.int64)[hit["primitive_ids"].numpy().astype(np.int64)]
    uv = hit["primitive_uvs"].numpy().astype(np.float64)
    weights = np.stack([1.0 - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]], axis=1)
    vertex_labels = classify_colors(mesh.vertex_colors, palette)[faces]  # (M, 3)
    votes = np.zeros((len(points), len(palette)))
    for corner in range(3):
        known = vertex_labels[:, corner] >= 0
        np.add.at(votes, (np.nonzero(known)[0], vertex_labels[known, corner]), weights[known, corner])
    return np.where(votes.max(axis=1) > 0, np.argmax(votes, axis=1), -1)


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
    labels: np.ndarray | None = None  # (M,) index into the model's colour palette, -1: unknown


@dataclass
class _Model:
    fine: _Level  # object frame
    coarse: _Level  # twice the voxel: the many hypotheses are first sorted out on this one
    raycaster: object  # open3d RaycastingScene of the mesh, object frame
    features: np.ndarray  # (M, 33) FPFH of the fine level
    diameter: float
    centre: np.ndarray  # centre of the bounding box, object frame
    envelope: np.ndarray  # (K, 3, 3) rotations mapping the bounding box onto itself
    grid: NearestGrid  # nearest coarse-level point, for the many-start coarse ICP
    palette: np.ndarray | None = None  # (P >= 2, 2) chromaticities of the mesh's colours, or None
    faces: list[_Plane] | None = None  # large planar faces of the outer surface, largest first

    @property
    def voxel(self) -> float:
        return self.fine.voxel


def _level(points: np.ndarray, voxel: float, normals: np.ndarray | None = None,
           camera: np.ndarray | None = None, spacing: float = 0.0) -> _Level:
    """Voxelise; keep the given normals, or estimate them (turned towards `camera` when known)
    from neighbours within 3 voxels or 3 point spacings, whichever is wider."""
    o3d = _open3d()
    points, normals = voxel_downsample(points, voxel, normals)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    if normals is None:
        cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=3 * max(voxel, spacing), max_nn=30))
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
    color: float = 1.0  # share of colour-classified observed inliers agreeing with the model


def _outer_surface(mesh: Mesh, points: np.ndarray, normals: np.ndarray, diameter: float) -> tuple[np.ndarray, np.ndarray]:
    """The surface samples that lie on the outside of the solid.

    Meshes built from several overlapping parts (a simulator's box primitives) have faces inside
    the solid that no camera can see; left in, they would make every pose look partly unobserved.
    A ray leaving such a face along its outward normal starts inside another part, so the first
    face it meets is met from behind; from an outer face it escapes or meets a face from the front.
    """
    o3d = _open3d()
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(np.asarray(mesh.vertices, dtype=np.float32), np.asarray(mesh.faces, dtype=np.uint32))
    start = points + (1e-5 + 1e-4 * diameter) * normals
    hit = scene.cast_rays(o3d.core.Tensor(np.hstack([start, normals]).astype(np.float32)))
    met = np.isfinite(hit["t_hit"].numpy())
    hit_normals = hit["primitive_normals"].numpy()
    from_behind = met & (np.einsum("ij,ij->i", hit_normals, normals) > 0)
    if np.mean(from_behind) > 0.95:  # wound inwards after all: keep everything rather than nothing
        return points, normals
    return points[~from_behind], normals[~from_behind]


def _envelope_rotations(extent: np.ndarray, tolerance: float = 0.05) -> np.ndarray:
    """Rotations mapping a bounding box of these extents onto itself (sides within `tolerance`
    count as equal). A pose and its turns by these look alike from far; only details (a hole, a
    prong, a handle) tell them apart, so each is tried before the refinement."""
    from foci_core.symmetry import SYMMETRIES

    cube = SYMMETRIES["cube"].rotations
    permuted = np.abs(np.einsum("kij,j->ki", cube, extent))
    same = np.all(np.abs(permuted - extent) <= tolerance * np.max(extent), axis=1)
    return cube[same]


@dataclass
class _Plane:
    """A planar patch: outward (model) or camera-facing (scene) normal, the centre of its extent,
    its principal in-plane axis and its extents along that axis and the one across."""

    normal: np.ndarray
    centre: np.ndarray
    axis: np.ndarray
    extent: np.ndarray  # (2,) along `axis`, along normal x axis
    points: int


def _patch(points: np.ndarray, normal: np.ndarray, trim: float = 0.0) -> _Plane:
    """The _Plane of coplanar `points` with this normal (principal axis by PCA); the extent
    leaves out the `trim` share of points at each end (stray points of an observed cloud)."""
    centroid = points.mean(axis=0)
    flat = points - centroid
    flat -= np.outer(flat @ normal, normal)
    _, _, vt = np.linalg.svd(flat, full_matrices=False)
    axis = vt[0] - normal * (vt[0] @ normal)
    axis /= np.linalg.norm(axis)
    frame = np.stack([axis, np.cross(normal, axis)])
    uv = flat @ frame.T
    lo, hi = np.percentile(uv, 100 * trim, axis=0), np.percentile(uv, 100 * (1 - trim), axis=0)
    return _Plane(normal, centroid + 0.5 * (lo + hi) @ frame, axis, hi - lo, len(points))


def _model_faces(points: np.ndarray, normals: np.ndarray, voxel: float, count: int = 6,
                 min_share: float = 0.03) -> list[_Plane]:
    """The `count` largest planar faces among outer-surface samples (whose normals are their
    triangles' normals): samples grouped by normal, then by offset along it."""
    keys = np.round(normals, 3)
    _, group = np.unique(keys, axis=0, return_inverse=True)
    group = group.reshape(-1)
    out = []
    for g in range(group.max() + 1):
        members = np.nonzero(group == g)[0]
        if len(members) < min_share * len(points):
            continue
        normal = normals[members[0]] / np.linalg.norm(normals[members[0]])
        offset = points[members] @ normal
        order = np.argsort(offset)
        breaks = np.nonzero(np.diff(offset[order]) > 0.5 * voxel)[0] + 1
        for run in np.split(order, breaks):
            if len(run) >= min_share * len(points):
                out.append(_patch(points[members[run]], normal))
    out.sort(key=lambda f: -f.points)
    return out[:count]


def _scene_planes(level: "_Level", count: int = 2, min_share: float = 0.2) -> list[_Plane]:
    """Up to `count` dominant planes of an observed cloud (deterministic RANSAC seeded by every
    k-th point and its normal), each taking at least `min_share` of the points."""
    points, normals = level.points, level.normals
    left = np.arange(len(points))
    out = []
    for _ in range(count):
        if len(left) < max(10, min_share * len(points)):
            break
        seeds = left[:: max(1, len(left) // 100)]
        n = normals[seeds]
        dist = np.abs((points[left][None] - points[seeds][:, None]) @ n[..., None])[..., 0]
        agree = np.abs(normals[left] @ n.T).T > 0.9
        inlier = (dist < level.voxel) & agree
        best = int(np.argmax(inlier.sum(axis=1)))
        members = left[inlier[best]]
        if len(members) < min_share * len(points):
            break
        _, _, vt = np.linalg.svd(points[members] - points[members].mean(axis=0), full_matrices=False)
        normal = vt[2] if vt[2] @ normals[members].mean(axis=0) > 0 else -vt[2]
        out.append(_patch(points[members], normal, trim=0.01))
        left = left[~inlier[best]]
    return out


class NearestGrid:
    """Nearest-point look-up by a precomputed grid: each cell of a box around the points keeps the
    index of the point nearest its centre. Approximate (off by up to a cell) but a plain array
    gather, which is what the many-start coarse ICP needs."""

    def __init__(self, points: np.ndarray, margin: float, cell: float, max_cells: int = 32):
        lo, hi = points.min(axis=0) - margin, points.max(axis=0) + margin
        cell = max(cell, float(np.max(hi - lo)) / max_cells)
        self.origin, self.cell = lo, cell
        self.shape = np.ceil((hi - lo) / cell).astype(np.int64) + 1
        axes = [lo[i] + cell * (np.arange(self.shape[i]) + 0.5) for i in range(3)]
        centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        self.index = cKDTree(points).query(centres, k=1)[1].astype(np.int32)

    def query(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(index of the nearest stored point, True where `points` lie inside the grid)."""
        ijk = np.floor((points - self.origin) / self.cell).astype(np.int64)
        inside = np.all((ijk >= 0) & (ijk < self.shape), axis=-1)
        ijk = np.where(inside[..., None], ijk, 0)
        flat = (ijk[..., 0] * self.shape[1] + ijk[..., 1]) * self.shape[2] + ijk[..., 2]
        return self.index[flat], inside


def batched_point_to_plane(source: np.ndarray, target: "_Level", nearest, inits: np.ndarray,
                           max_distance: float, iterations: int, source_normals: np.ndarray | None = None,
                           oriented: bool = True, min_agreement: float = 0.5) -> np.ndarray:
    """Point-to-plane ICP of one source cloud from many starts at once: (K, 4, 4) transforms
    taking `source` (N, 3) onto `target` (points with normals). `nearest((K, N, 3) points)` gives
    (index of the nearest target point, found). Each iteration matches every moved point to its
    nearest target point within `max_distance` and solves the linearised 6-DoF least-squares
    step of each start. With `source_normals`, a match whose normals' cosine is below
    `min_agreement` (up to sign unless `oriented`) is dropped: the floor of a tray must not slide
    onto its bottom. Far starts need a low bar (-0.5: only opposite faces), near ones a high one."""
    transforms = np.array(inits, dtype=np.float64)
    k = len(transforms)
    for _ in range(iterations):
        # matmul rather than einsum: several times faster for these (K, N, 3) stacks
        rot_t = np.swapaxes(transforms[:, :3, :3], 1, 2)
        moved = source[None] @ rot_t + transforms[:, None, :3, 3]
        index, inside = nearest(moved)
        q, n = target.points[index], target.normals[index]
        valid = inside & (np.sum((moved - q) ** 2, axis=2) < max_distance ** 2)
        if source_normals is not None:
            agree = np.sum((source_normals[None] @ rot_t) * n, axis=2)
            valid &= (agree if oriented else np.abs(agree)) > min_agreement
        rows = np.concatenate([np.cross(moved, n), n], axis=2) * valid[..., None]
        residual = -np.sum((moved - q) * n, axis=2) * valid
        lhs = np.swapaxes(rows, 1, 2) @ rows + 1e-9 * np.eye(6)
        step = np.linalg.solve(lhs, np.swapaxes(rows, 1, 2) @ residual[..., None])[..., 0]
        update = np.broadcast_to(np.eye(4), (k, 4, 4)).copy()
        update[:, :3, :3] = axis_angle_to_matrix(step[:, :3])
        update[:, :3, 3] = step[:, 3:]
        transforms = np.where((valid.sum(axis=1) >= 6)[:, None, None], update @ transforms, transforms)
    return transforms


class _View:
    """The camera that took the cloud: where it is and, when its intrinsics are known, which
    pixels it has and what other observed objects hide in each (so that surface outside the
    image or behind another object is not expected to be seen)."""

    def __init__(self, position: np.ndarray, camera: CameraInfo | None = None,
                 occluders: np.ndarray | None = None, tolerance: float = 0.005):
        self.position = np.asarray(position, dtype=np.float64)
        self.camera, self.tolerance = camera, tolerance
        self.occluder_depth = None
        if camera is not None:
            self.occluder_depth = np.full(camera.width * camera.height, np.inf)
            if occluders is not None and len(occluders):
                inside, index, depth = self.project(occluders)
                np.minimum.at(self.occluder_depth, index[inside], depth[inside])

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

    def can_see(self, world: np.ndarray) -> np.ndarray:
        """Which world points fall inside the image and are not behind another observed object."""
        if self.camera is None:
            return np.ones(len(world), dtype=bool)
        inside, index, depth = self.project(world)
        return inside & (self.occluder_depth[index] > depth - self.tolerance)


def _first_hits(raycaster, origins: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For (K, 3) origins and (K, M, 3) targets: (distance to each target, distance to the first
    mesh surface on the way), both (K, M)."""
    o3d = _open3d()
    rays = targets - origins[:, None]
    distance = np.linalg.norm(rays, axis=2)
    rays = rays / np.maximum(distance, 1e-12)[..., None]
    packed = np.concatenate([np.broadcast_to(origins[:, None], rays.shape), rays], axis=2)
    hits = raycaster.cast_rays(o3d.core.Tensor(packed.reshape(-1, 6).astype(np.float32)))["t_hit"].numpy()
    return distance, hits.reshape(distance.shape)


class RegistrationEstimator(PoseEstimator):
    """Mesh-to-partial-cloud registration: FPFH + RANSAC hypotheses, ICP refinement, scored by
    fitness and camera-facing coverage."""

    config_class = RegistrationConfig
    _SCORE_POINTS = 400  # at most about this many observed / model points per score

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
        camera = observation.camera if self.config.use_camera else None
        others = [c for n, c in observation.clouds.items() if n != name and len(c)]
        occluders = np.concatenate(others) if others else None
        colors = (observation.colors or {}).get(name) if self.config.use_color else None
        return self.register(observation.clouds[name], mesh, camera, occluders, colors)

    def register(self, points: np.ndarray, mesh: Mesh, camera: CameraInfo | np.ndarray | None = None,
                 occluders: np.ndarray | None = None, colors: np.ndarray | None = None) -> PoseEstimate:
        """World pose of `mesh`'s object from its observed world-frame `points`.

        `camera` (the CameraInfo, or only the camera's world position) enables the coverage and
        violation scores; without it only fitness counts. With a CameraInfo, surface outside the
        image or behind `occluders` (world points of other objects) is not expected to be seen.
        `colors` ((N, 3) uint8, row by row with `points`) add the colour agreement to the score
        when the mesh has vertex colours of two hues or more and `use_color` is on.
        Fewer than `min_points` points give confidence 0 and `info["failure"]`.
        """
        started = time.perf_counter()
        cfg = self.config
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        finite = np.all(np.isfinite(points), axis=1)
        if colors is not None and len(colors) != len(points):
            colors = None  # not aligned with the points: better no colour than wrong colour
        points = points[finite]
        model = self._model(mesh)
        labels = None
        if colors is not None and cfg.use_color and model.palette is not None:
            labels = classify_colors(np.asarray(colors).reshape(-1, 3)[finite], model.palette)
        count = len(voxel_downsample(points, model.voxel)[0])
        if count < cfg.min_points:
            centre = points.mean(axis=0) if len(points) else np.zeros(3)
            return PoseEstimate(Pose.from_rt(None, centre), 0.0, {
                "estimator": "registration", "failure": f"{count} observed points (< {cfg.min_points})",
                "points": int(len(points)), "seconds": time.perf_counter() - started})
        if isinstance(camera, CameraInfo):
            view = _View(camera.extrinsics.translation, camera, occluders)
        else:
            view = None if camera is None else _View(camera)
        position = None if view is None else view.position
        # Sparse views (a far or low-resolution camera) leave gaps wider than the voxel between
        # observed points; normals need wider neighbourhoods there, and coverage must not count
        # those gaps as unseen surface.
        raw_tree = cKDTree(points)
        spacing = float(np.median(raw_tree.query(points, k=2)[0][:, 1]))
        reach = 1.5 * spacing
        fine = _level(points, model.voxel, camera=position, spacing=spacing)
        coarse = _level(points, model.coarse.voxel, camera=position, spacing=spacing)
        if labels is not None:  # a voxel mean takes the colour class of the raw point nearest it
            fine.labels = labels[raw_tree.query(fine.points, k=1)[1]]
            coarse.labels = labels[raw_tree.query(coarse.points, k=1)[1]]
        rng = np.random.default_rng(cfg.seed)

        hypotheses = self._grid_hypotheses(fine.points, model, position)
        hypotheses += self._plane_hypotheses(fine, model)
        if cfg.global_method != "none":
            scene_features = self._fpfh(fine.cloud, model.voxel)
            if cfg.global_method in ("ransac", "both"):
                hypotheses += self._ransac(fine.points, scene_features, model, rng)
            if cfg.global_method in ("fgr", "both"):
                hypotheses.append(self._fgr(fine.cloud, scene_features, model))

        # A few hundred points steer the coarse stage as well as all of them, at a fraction of the cost.
        stride = max(1, len(coarse.points) // 200)
        oriented = view is not None  # scene normals point at the camera only when it is known
        moved = batched_point_to_plane(coarse.points[::stride], model.coarse, model.grid.query,
                                       np.stack([h.transform for h in hypotheses]),
                                       self._coarse_distance(model.diameter, model.voxel), cfg.coarse_iterations,
                                       coarse.normals[::stride], oriented, min_agreement=-0.5)
        for h, transform in zip(hypotheses, moved):
            h.transform = transform
        self._score(hypotheses, coarse, model.coarse, model.raycaster, view, reach)
        best = self._distinct_best(hypotheses, cfg.refine_top, model.voxel)
        hypotheses += self._envelope_variants(best[:2], model, coarse, view, reach)
        best = self._distinct_best(hypotheses, cfg.refine_top, model.voxel)
        half = max(cfg.fine_iterations // 2, 1)

        def nearest(points):
            _, index = model.fine.tree.query(points.reshape(-1, 3), k=1)
            return index.reshape(points.shape[:-1]), np.ones(points.shape[:-1], dtype=bool)

        def point_to_plane(transforms, stages):
            for distance, iterations in stages:
                transforms = batched_point_to_plane(fine.points, model.fine, nearest, transforms, distance,
                                                    iterations, fine.normals, oriented)
            return transforms

        if cfg.refinement == "gicp":
            for h in best:
                h.transform = self._icp(fine, model.fine, h.transform, 3 * model.voxel, half)
                h.transform = self._icp(fine, model.fine, h.transform, cfg.inlier_distance * model.voxel,
                                        cfg.fine_iterations - half, fine=True)
        else:
            transforms = point_to_plane(np.stack([h.transform for h in best]),
                                        ((3 * model.voxel, half), (cfg.inlier_distance * model.voxel,
                                                                   cfg.fine_iterations - half)))
            for h, transform in zip(best, transforms):
                h.transform = transform
        self._score(best, fine, model.fine, model.raycaster, view, reach, thin=False)
        if cfg.refinement == "gicp" and cfg.polish_margin > 0:
            # Where a model face can slide within the seen surface (a drawer front rolling about
            # its normal, held only by its handle) Generalized ICP may stop degrees off; matches
            # that must agree in normal then pull on the edges. Kept only where clearly better;
            # tried on the two leaders only (it is a local fix, not a new start).
            best.sort(key=lambda h: -h.score)
            leaders = best[:2]
            polished = [_Hypothesis(t, h.origin + "+polish") for h, t in zip(
                leaders, point_to_plane(np.stack([h.transform for h in leaders]),
                                        ((cfg.inlier_distance * model.voxel, max(cfg.fine_iterations // 4, 1)),)))]
            self._score(polished, fine, model.fine, model.raycaster, view, reach, thin=False)
            best = [p if p.score > h.score + cfg.polish_margin else h for h, p in zip(leaders, polished)] + best[2:]
        winner = max(best, key=lambda h: h.score)
        if cfg.upright_margin > 0:
            # A near tie is a view that cannot tell the poses apart (an open-fronted box seen from
            # the front looks the same upside down); objects usually stand as modelled.
            close = [h for h in best if h.score >= winner.score - cfg.upright_margin]
            up = np.array([np.linalg.inv(h.transform)[2, 2] for h in close])
            winner = max((h for h, u in zip(close, up) if u >= up.max() - 0.1), key=lambda h: h.score)
        pose = Pose(np.linalg.inv(winner.transform))
        confidence = winner.fitness * winner.coverage * (1 - winner.violation) * winner.color
        info = {
            "estimator": "registration", "fitness": winner.fitness, "coverage": winner.coverage,
            "violation": winner.violation, "inlier_rmse": winner.rmse, "hypothesis": winner.origin,
            "hypotheses": len(hypotheses), "points": int(len(points)), "voxel": model.voxel}
        if labels is not None:
            info["color"] = winner.color
        info["seconds"] = time.perf_counter() - started
        return PoseEstimate(pose, float(np.clip(confidence, 0, 1)), info)

    # ------------------------------------------------------------------ model
    @staticmethod
    def _coarse_distance(diameter: float, voxel: float) -> float:
        """Correspondence reach of the coarse ICP: wide, since the starts are rough."""
        return max(4 * voxel, 0.25 * diameter)

    def _model(self, mesh: Mesh) -> _Model:
        colors = b"" if mesh.vertex_colors is None else np.ascontiguousarray(mesh.vertex_colors, np.uint8).tobytes()
        digest = hashlib.sha1(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes()
                              + np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes() + colors).hexdigest()
        if digest in self._models:
            return self._models[digest]
        cfg = self.config
        extent = np.ptp(np.asarray(mesh.vertices, dtype=np.float64), axis=0)
        diameter = float(np.linalg.norm(extent))
        voxel = cfg.voxel_size or float(np.clip(diameter / 40.0, cfg.min_voxel, cfg.max_voxel))
        rng = np.random.default_rng(cfg.seed)
        samples, normals = sample_surface(mesh, cfg.model_points, rng)
        samples, normals = _outer_surface(mesh, samples, normals, diameter)
        faces = _model_faces(samples, normals, voxel, cfg.plane_faces)
        fine, coarse = _level(samples, voxel, normals), _level(samples, 2 * voxel, normals)
        raycaster = _open3d().t.geometry.RaycastingScene()
        raycaster.add_triangles(np.asarray(mesh.vertices, dtype=np.float32), np.asarray(mesh.faces, dtype=np.uint32))
        lo, hi = np.min(mesh.vertices, axis=0), np.max(mesh.vertices, axis=0)
        grid = NearestGrid(coarse.points, self._coarse_distance(diameter, voxel), voxel)
        palette = None
        if cfg.use_color and mesh.vertex_colors is not None and len(mesh.vertex_colors) == len(mesh.vertices):
            palette = color_palette(mesh.vertex_colors)
        if palette is not None:
            fine.labels = _surface_labels(raycaster, mesh, palette, fine.points)
            coarse.labels = _surface_labels(raycaster, mesh, palette, coarse.points)
        model = _Model(fine, coarse, raycaster, self._fpfh(fine.cloud, voxel), diameter, 0.5 * (lo + hi),
                       _envelope_rotations(hi - lo), grid, palette, faces)
        self._models[digest] = model
        return model

    @staticmethod
    def _fpfh(cloud, voxel: float) -> np.ndarray:
        o3d = _open3d()
        feature = o3d.pipelines.registration.compute_fpfh_feature(
            cloud, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel, max_nn=40))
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

    def _plane_hypotheses(self, scene: _Level, model: _Model, keep: int = 12) -> list[_Hypothesis]:
        """Poses laying a large planar model face onto a dominant observed plane, in the four
        quarter turns that line up their principal axes. Of an object mostly hidden (a drawer
        inside its cabinet) one face may be all that is seen: features and centroid-placed
        rotations then miss, while the face pins down all but these few turns."""
        out = []
        if not model.faces:
            return out
        for plane in _scene_planes(scene):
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
                    out.append(_Hypothesis(obj.inv().matrix, "plane"))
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

    def _envelope_variants(self, seeds: list[_Hypothesis], model: _Model, coarse: _Level,
                           view: _View | None, gap: float) -> list[_Hypothesis]:
        """Each seed turned about the model's box centre by every envelope rotation, scored."""
        out = []
        for h in seeds:
            for g in model.envelope:
                if np.allclose(g, np.eye(3)):
                    continue
                turn = np.eye(4)
                turn[:3, :3], turn[:3, 3] = g, model.centre - g @ model.centre
                out.append(_Hypothesis(turn @ h.transform, h.origin + "+envelope"))
        if out:
            self._score(out, coarse, model.coarse, model.raycaster, view, gap)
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
        """open3d ICP (point-to-plane; Generalized ICP when `fine` and so configured)."""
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

    def _score(self, hypotheses: list[_Hypothesis], scene: _Level, model: _Level, raycaster,
               view: _View | None, gap: float, thin: bool = True) -> None:
        """Fitness, coverage (model points the camera would see that have an observed point
        within max(inlier distance, `gap`)), violation and RMSE of each hypothesis, and its score;
        all hypotheses in one ray-casting call each."""
        o3d = _open3d()
        threshold = self.config.inlier_distance * model.voxel
        transforms = np.stack([h.transform for h in hypotheses])
        rot, trans = transforms[:, :3, :3], transforms[:, :3, 3]
        rot_t = np.swapaxes(rot, 1, 2)
        k = len(hypotheses)
        # Evenly thinned samples judge a pose as well as all points and keep many poses cheap.
        stride = (lambda n: max(1, n // self._SCORE_POINTS)) if thin else (lambda n: 1)
        observed = scene.points[:: stride(len(scene.points))]
        surface = model.points[:: stride(len(model.points))]

        local = observed[None] @ rot_t + trans[:, None]
        dist = raycaster.compute_distance(o3d.core.Tensor(local.reshape(-1, 3).astype(np.float32)))
        dist = dist.numpy().astype(np.float64).reshape(k, -1)
        inside = dist < threshold
        fitness = inside.mean(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            rmse = np.sqrt(np.sum(np.where(inside, dist ** 2, 0.0), axis=1) / inside.sum(axis=1))
        coverage, violation = np.ones(k), np.zeros(k)
        if view is not None:
            # Ray casting against the mesh in its own frame, from the camera placed by each
            # hypothesis: the camera must see the model points it would see (coverage), and must
            # not have seen any observed point through the posed mesh (violation).
            eyes = (rot @ view.position[:, None])[..., 0] + trans
            distance, first = _first_hits(raycaster, eyes, np.broadcast_to(surface, (k,) + surface.shape))
            visible = first >= distance - 0.5 * model.voxel
            world = (surface[None] - trans[:, None]) @ rot  # R^T (p - t), row-wise
            expected = visible & view.can_see(world.reshape(-1, 3)).reshape(k, -1)
            near, _ = scene.tree.query(world.reshape(-1, 3), k=1, distance_upper_bound=max(threshold, gap))
            covered = expected & np.isfinite(near).reshape(k, -1)
            coverage = covered.sum(axis=1) / np.maximum(expected.sum(axis=1), 1)
            coverage[expected.sum(axis=1) == 0] = 0.0
            distance, first = _first_hits(raycaster, eyes, local)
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
        for i, h in enumerate(hypotheses):
            h.fitness, h.coverage, h.violation = float(fitness[i]), float(coverage[i]), float(violation[i])
            h.rmse = float(rmse[i]) if np.isfinite(rmse[i]) else np.inf
            rmse_term = h.rmse / threshold if np.isfinite(h.rmse) else 1.0
            h.score = h.fitness * h.coverage * (1.0 - h.violation) - 0.05 * rmse_term
            if color is not None:
                h.color = float(color[i])
                h.score = h.fitness * h.coverage * (1.0 - h.violation) * h.color - 0.05 * rmse_term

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

