"""Depth noise measured from one picture, and an edge-keeping filter for it, as a real RGB-D
camera's driver offers one (a RealSense's spatial filter): a grounding reads the filtered picture.

    from foci_core.perception.depth import denoised
    frame = denoised(frame)  # the same pixels, in the same rows; depth filtered where it is noisy

The noise is measured, not configured: on a plane, depth changes smoothly from pixel to pixel, so
the second difference of three neighbours in a row is noise alone (its spread is sqrt(6) times
the noise's), and its median over the image is untouched by the edges between objects. A picture
whose noise is below `floor` is given back as it is (a rendered depth image), so the filter costs
nothing where there is nothing to filter.

The filter fits a plane to each pixel's neighbours (a square window) on its own surface and
takes the plane's depth there: a face keeps its slope, and a jump to another object is never
averaged across.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from foci_core.types import CameraFrame

NOISE_FLOOR = 0.0005  # m: depth noise below this is left as it is
EDGE = 0.01  # m: neighbours farther apart in depth than this lie on different surfaces
INTERIOR = 0.8  # a pixel whose plane keeps fewer of its window's pixels than this is by an edge


def depth_image(frame: CameraFrame, row_step: int = 1) -> np.ndarray:
    """(H, W) depth along the camera's z axis of every pixel of `frame` (m); NaN where it has
    none. With `row_step` > 1 only every row_step-th row is filled (enough to measure the noise)."""
    camera = frame.info
    rows = frame.pixels[:, 0]
    chosen = slice(None) if row_step == 1 else rows % row_step == 0
    world = np.asarray(frame.points, np.float64)[chosen]
    # the z row of the world-to-camera transform: all the depth needs
    to_camera = camera.extrinsics.inv().matrix
    image = np.full((camera.height, camera.width), np.nan)
    image[rows[chosen], frame.pixels[chosen, 1]] = world @ to_camera[2, :3] + to_camera[2, 3]
    return image


def depth_noise(image: np.ndarray) -> float:
    """The standard deviation of the noise of a depth image (m), from its second differences
    along rows over three pixels of one surface; 0 where no such three are found."""
    a, b, c = image[:, :-2], image[:, 1:-1], image[:, 2:]
    with np.errstate(invalid="ignore"):
        same = (np.abs(a - b) < EDGE) & (np.abs(c - b) < EDGE)
    second = np.abs(a - 2.0 * b + c)[same]
    if not len(second):
        return 0.0
    return float(1.4826 * np.median(second) / np.sqrt(6.0))


def filtered_depth(image: np.ndarray, noise: float, radius: int = 2) -> np.ndarray:
    """Each pixel's depth replaced by a plane fitted to the pixels within `radius` of it (a
    square), evaluated at its own place: first to those within EDGE of its depth, then again to
    those within 3 `noise` of that plane (another surface's pixels drop out). A plane, not a
    median: a face seen at a grazing angle changes depth by millimetres from pixel to pixel, and
    a median of the neighbours near the noisy centre's depth keeps the centre's noise. NaN stays
    NaN."""
    height, width = image.shape
    padded = np.pad(image, radius, constant_values=np.nan)
    size = 2 * radius + 1
    offsets = [(dy, dx) for dy in range(size) for dx in range(size)]
    valid = np.isfinite(image)
    centre = image[valid]
    # depths relative to the centre's, in float32: millimetres, not metres, are what is fitted
    window = np.stack([padded[dy : dy + height, dx : dx + width][valid] - centre for dy, dx in offsets])
    window = window.astype(np.float32)  # (K, N)
    u = np.array([dx - radius for _, dx in offsets], np.float32)  # (K,) pixel offsets
    v = np.array([dy - radius for dy, _ in offsets], np.float32)
    with np.errstate(invalid="ignore"):
        keep = np.abs(window) < EDGE
    for _ in range(2):
        a, b, c = _plane(window, keep, u, v)
        with np.errstate(invalid="ignore"):
            keep = np.abs(window - (a[None] + u[:, None] * b[None] + v[:, None] * c[None])) < 3.0 * noise
    # A pixel by an edge (another surface in its window) keeps its own depth: a plane fitted
    # beside a silhouette leans towards the other surface, and lifts a table pixel off the table.
    interior = keep.sum(axis=0) >= INTERIOR * np.isfinite(window).sum(axis=0)
    shift = np.where(np.isfinite(a) & interior, a, 0.0).astype(np.float32)
    out = np.full_like(image, np.nan)
    out[valid] = centre + shift
    return out


def _plane(window: np.ndarray, keep: np.ndarray, u: np.ndarray, v: np.ndarray):
    """Least-squares depth = a + b u + c v over the kept pixels of each column of `window`
    (Cramer's rule on the 3x3 normal equations); NaN where fewer than six pixels are kept (a
    plane through so few is the noise's)."""
    w = keep.astype(np.float32)
    z = np.where(keep, window, np.float32(0.0))
    n, su, sv = w.sum(axis=0), u @ w, v @ w
    suu, suv, svv = (u * u) @ w, (u * v) @ w, (v * v) @ w
    sz, suz, svz = z.sum(axis=0), u @ z, v @ z
    det = n * (suu * svv - suv * suv) - su * (su * svv - suv * sv) + sv * (su * suv - suu * sv)
    with np.errstate(invalid="ignore", divide="ignore"):
        a = (sz * (suu * svv - suv * suv) - su * (suz * svv - suv * svz) + sv * (suz * suv - suu * svz)) / det
        b = (n * (suz * svv - suv * svz) - sz * (su * svv - suv * sv) + sv * (su * svz - suz * sv)) / det
        c = (n * (suu * svz - suz * suv) - su * (su * svz - suz * sv) + sz * (su * suv - suu * sv)) / det
    few = (n < 6) | (np.abs(det) < 1e-6)
    return np.where(few, np.nan, a), np.where(few, np.nan, b), np.where(few, np.nan, c)


def denoised(frame: CameraFrame, floor: float = NOISE_FLOOR, radius: int = 2) -> CameraFrame:
    """`frame` with its depth filtered (`filtered_depth`) where its measured noise is over
    `floor`, each point moved along its own ray; the frame itself where it is not. The points
    keep their rows, so whatever indexes the frame's points indexes the result's."""
    noise = depth_noise(depth_image(frame, row_step=4))  # every 4th row measures it as well
    if noise <= floor:
        return frame
    image = depth_image(frame)
    rows, cols = frame.pixels[:, 0], frame.pixels[:, 1]
    ratio = filtered_depth(image, noise, radius)[rows, cols] / image[rows, cols]
    camera = frame.info.extrinsics
    local = camera.inv().apply(np.asarray(frame.points, np.float64)) * ratio[:, None]
    return replace(frame, points=camera.apply(local))
