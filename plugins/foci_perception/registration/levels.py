"""A cloud voxelised at one resolution, with what the search and the scores need: normals, a
k-d tree, the open3d cloud and (where colours are known) each point's colour class."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from foci_core.errors import EnvironmentProblem
from foci_core.perception.pointcloud import voxel_downsample


def require_open3d():
    """The open3d module, or a one-line error saying how to install it."""
    try:
        import open3d as o3d
    except ImportError as exc:
        hint = (
            " (Debian: apt-get install libusb-1.0-0)" if "libusb" in str(exc) else " (pip install 'foci[perception]')"
        )
        raise EnvironmentProblem(
            f"the registration pose estimator needs open3d, which failed to import: {exc}{hint}"
        ) from exc
    if hasattr(o3d.utility, "set_max_threads"):
        # open3d's ICP sums its normal equations over TBB threads in whatever order they finish,
        # so the same clouds gave poses a few ULP apart from one call to the next; on one thread
        # an estimate is bit-reproducible, at no measurable cost (25 estimates: 13.0 s vs 12.2 s)
        o3d.utility.set_max_threads(1)
    return o3d


@dataclass
class Level:
    """A voxelised cloud at one resolution."""

    points: np.ndarray  # (M, 3)
    normals: np.ndarray  # (M, 3), outward for a model, towards the camera for a scene
    tree: cKDTree
    cloud: object  # open3d PointCloud with normals
    voxel: float
    labels: np.ndarray | None = None  # (M,) index into the model's colour palette, -1: unknown


def build_level(
    points: np.ndarray,
    voxel: float,
    normals: np.ndarray | None = None,
    camera: np.ndarray | None = None,
    spacing: float = 0.0,
) -> Level:
    """Voxelise; keep the given normals, or estimate them (turned towards `camera` when known)
    from neighbours within 3 voxels or 3 point spacings, whichever is wider."""
    o3d = require_open3d()
    points, normals = voxel_downsample(points, voxel, normals)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    if normals is None:
        cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=3 * max(voxel, spacing), max_nn=30))
        if camera is not None:
            cloud.orient_normals_towards_camera_location(np.asarray(camera, dtype=np.float64))
        normals = np.asarray(cloud.normals).copy()
    else:
        cloud.normals = o3d.utility.Vector3dVector(normals)
    return Level(points, normals, cKDTree(points), cloud, voxel)


def fpfh(cloud, voxel: float) -> np.ndarray:
    """(M, 33) FPFH features of an open3d cloud with normals."""
    o3d = require_open3d()
    feature = o3d.pipelines.registration.compute_fpfh_feature(
        cloud, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel, max_nn=40)
    )
    return np.asarray(feature.data).T.copy()
