"""The canonical gripper: the frame skills are learned in and the point cloud that stands for it.

The canonical TCP is the Panda hand's grasp point (`panda_hand_tcp`): z the approach direction,
y the fingers' closing direction, the fingertips 9.5 mm past it. Every embodiment maps this frame
to its own tool frame (`Embodiment.tcp_offset`) and gives the policy this cloud as the source of
its gripper-object interactions, so that a skill learned with one gripper runs on another.
"""

from __future__ import annotations

import numpy as np


def canonical_gripper_cloud(count: int, seed: int = 0) -> np.ndarray:
    """Points on a two-finger parallel gripper in its TCP frame (z: approach, y: closing).

    Only its shape's consistency matters: it is the same input in training and at test time.
    Palm 0.2 x 0.06 x 0.04 m behind the TCP, two fingers 0.02 x 0.02 x 0.05 m at +-0.04 m.
    """
    rng = np.random.default_rng(seed)
    boxes = [  # (centre, half extents)
        (np.array([0.0, 0.0, -0.075]), np.array([0.03, 0.1, 0.02])),
        (np.array([0.0, 0.04, -0.03]), np.array([0.01, 0.01, 0.025])),
        (np.array([0.0, -0.04, -0.03]), np.array([0.01, 0.01, 0.025])),
    ]
    areas = np.array([2 * (h[0] * h[1] + h[1] * h[2] + h[0] * h[2]) for _, h in boxes])
    counts = np.floor(count * areas / areas.sum()).astype(int)
    counts[0] += count - counts.sum()
    points = []
    for (centre, half), n in zip(boxes, counts):
        p = rng.uniform(-1, 1, size=(n, 3))
        axis = rng.integers(3, size=n)
        p[np.arange(n), axis] = np.sign(p[np.arange(n), axis] + 1e-9)  # push onto a face
        points.append(centre + p * half)
    return np.concatenate(points)
