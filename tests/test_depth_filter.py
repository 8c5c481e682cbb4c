"""The depth filter a grounding reads its picture through (`foci_core.perception.depth`): the
noise it measures from the picture alone, what it takes off, and what it leaves (edges, a clean
picture)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.ndimage import binary_dilation, binary_erosion

from foci_core.geometry.se3 import Pose
from foci_core.perception.depth import denoised, depth_image, depth_noise
from foci_core.types import CameraFrame, CameraInfo

WIDTH, HEIGHT, FOCAL = 320, 240, 280.0


def _scene_depth() -> np.ndarray:
    """A table seen at a slant (depth growing down the image by millimetres a row, as a table
    far from a camera looking down at it) with a box in front of it, 4 cm nearer."""
    rows, cols = np.mgrid[0:HEIGHT, 0:WIDTH].astype(float)
    depth = 0.6 + 0.004 * (HEIGHT - rows) + 0.0005 * cols
    box = (rows > 100) & (rows < 160) & (cols > 120) & (cols < 200)
    depth[box] -= 0.04
    return depth, box


def _frame(depth: np.ndarray) -> CameraFrame:
    intrinsics = np.array([[FOCAL, 0, WIDTH / 2], [0, FOCAL, HEIGHT / 2], [0, 0, 1.0]])
    rows, cols = np.mgrid[0:HEIGHT, 0:WIDTH]
    pixels = np.stack([rows.ravel(), cols.ravel()], axis=1).astype(np.int32)
    z = depth.ravel()
    local = np.stack([(pixels[:, 1] - WIDTH / 2) * z / FOCAL, (pixels[:, 0] - HEIGHT / 2) * z / FOCAL, z], axis=1)
    camera = Pose.from_axis_angle(np.array([2.2, 0.3, 0.1]), np.array([0.3, -0.2, 0.8]))  # turned, off the origin
    info = CameraInfo(intrinsics=intrinsics, extrinsics=camera, width=WIDTH, height=HEIGHT)
    return CameraFrame(points=camera.apply(local), colors=None, pixels=pixels, info=info)


def test_the_noise_is_measured_from_the_picture_and_a_clean_picture_is_left_as_it_is():
    depth, _ = _scene_depth()
    clean = _frame(depth)
    assert np.allclose(depth_image(clean), depth)
    assert depth_noise(depth_image(clean)) < 1e-4  # a plane's second differences are ~0
    assert denoised(clean) is clean
    noisy = depth + np.random.default_rng(0).normal(0.0, 0.002, depth.shape)
    assert abs(depth_noise(noisy) - 0.002) < 0.0003  # the box's edges do not count


def test_the_filter_takes_most_of_the_noise_off_and_keeps_the_edges():
    depth, box = _scene_depth()
    rng = np.random.default_rng(1)
    noisy = _frame(depth + rng.normal(0.0, 0.002, depth.shape))
    filtered = denoised(noisy)
    assert filtered.points.shape == noisy.points.shape and np.array_equal(filtered.pixels, noisy.pixels)
    error = depth_image(filtered) - depth
    assert np.sqrt(np.mean(error**2)) < 0.0008  # from 2 mm
    # the box's rim, both sides: neither the table nor the box is pulled towards the other
    rim = box & ~binary_erosion(box, iterations=2)  # the box's two outermost rows and columns
    outside = binary_dilation(box, iterations=2) & ~box  # ... and the table's two next to them
    for edge in (rim, outside):
        assert np.percentile(np.abs(error[edge]), 95) < 0.005
        assert abs(np.mean(error[edge])) < 0.001  # no bias towards the other surface
    # each point moved along its own ray: the same pixel, only the depth changed
    before, after = (noisy.info.extrinsics.inv().apply(f.points) for f in (noisy, filtered))
    rays = [p / np.linalg.norm(p, axis=1, keepdims=True) for p in (before, after)]
    assert np.allclose(rays[0], rays[1], atol=1e-9)


def test_render_ids_reads_the_picture_through_the_filter_so_its_masks_alone_differ():
    """The `w/ GT masks` upper bound cuts the same filtered picture as `model-search` reads: under
    depth noise its object points lie on the surface, not 2 mm about it (and `depth_filter:
    false` keeps the camera's noise)."""
    from foci_core.parts.privileged import GuardedSegmentation, grant_part
    from foci_core.plugins.registry import get_registry

    depth, box = _scene_depth()
    clean = _frame(depth)
    noisy = _frame(depth + np.random.default_rng(2).normal(0.0, 0.002, depth.shape))
    inside = np.flatnonzero(binary_erosion(box, iterations=3).ravel())
    table = np.flatnonzero(~binary_dilation(box, iterations=3).ravel())
    seg = GuardedSegmentation({"cube_a": inside, "cube_b": np.zeros(0, np.int64)}, None, table)
    noisy = replace(noisy, segmentation=seg)
    task = get_registry().task("stack-cube").spec
    errors = {}
    for setting in (True, False):
        part = get_registry().build("grounding", "render-ids", {"depth_filter": setting})
        grant_part(part)
        found = part.ground(noisy, None, task, {})
        errors[setting] = np.sqrt(np.mean(np.sum((found.clouds["cube_a"] - clean.points[inside]) ** 2, axis=1)))
    assert errors[False] > 0.0018  # the camera's 2 mm, along the rays
    assert errors[True] < 0.6 * errors[False]
