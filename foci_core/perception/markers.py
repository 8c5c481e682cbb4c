"""Markers: things the camera sees that have no body, such as a goal target drawn on the table.

A marker has no mesh to register, so its place is the centre of its points, and its frame keeps
the world's axes (a drawn target tells where, not which way).
"""

from __future__ import annotations

import numpy as np

from foci_core.geometry.se3 import Pose
from foci_core.types import Observation, PoseEstimate

MIN_POINTS = 10


def marker_estimate(observation: Observation, name: str) -> PoseEstimate | None:
    """The marker's frame from its points in `observation`; None where the camera missed it."""
    points = observation.clouds.get(name)
    if points is None or len(points) < MIN_POINTS:
        return None
    centre = np.asarray(points, dtype=np.float64).mean(axis=0)
    return PoseEstimate(Pose.from_rt(None, centre), 1.0, {"estimator": "marker-centroid", "points": len(points)})
