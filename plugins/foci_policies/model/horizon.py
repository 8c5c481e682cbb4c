"""How many waypoints an interaction model predicts when the segments decide (`horizon: auto`).

A fixed horizon spreads n poses over every segment alike: three points carry a short place well
and a crank's full turn not at all (they make a triangle of chords across its circle). `auto`
gives each model (one per interaction kind) as many waypoints as its longest training segment
needs for consecutive waypoints to lie at most `waypoint_spacing` metres apart along the
source's path in the target's frame, and at most `waypoint_turn_deg` apart in its rotation.

The samples should carry their segments finely (the Foci policy builds them with 64 poses per
segment under `auto`), so that their `rel_traj` is the segment's path; the model's dataset then
resamples each, evenly in time, to the horizon chosen.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from foci_core.geometry.se3 import Pose, rotation_angle
from foci_core.types import TrainingSample

from .config import ModelConfig


def path_length(rel_traj: Pose) -> tuple[float, float]:
    """(metres travelled, radians turned) along a pose sequence, summed step by step."""
    m = np.asarray(rel_traj.matrix, float).reshape(-1, 4, 4)
    if len(m) < 2:
        return 0.0, 0.0
    metres = float(np.linalg.norm(np.diff(m[:, :3, 3], axis=0), axis=1).sum())
    turns = rotation_angle(np.einsum("kji,kjl->kil", m[:-1, :3, :3], m[1:, :3, :3]))
    return metres, float(np.sum(turns))


def segment_horizon(rel_traj: Pose, spacing: float, turn: float, limit: int) -> int:
    """Waypoints (both ends included) for one segment: at least 2, at most `limit`."""
    metres, radians = path_length(rel_traj)
    gaps = max(metres / spacing, radians / turn)
    return int(min(max(1 + math.ceil(gaps - 1e-9), 2), limit))


def auto_horizon(samples: Iterable[TrainingSample], config: ModelConfig) -> int:
    """The waypoints the longest of `samples`' segments needs (`config.waypoint_spacing`,
    `waypoint_turn_deg`, at most `max_horizon`): the horizon of a model trained on them."""
    turn = math.radians(config.waypoint_turn_deg)
    return max(
        (segment_horizon(s.rel_traj, config.waypoint_spacing, turn, config.max_horizon) for s in samples), default=2
    )
