"""Relative motion of an interaction segment: T_rel = T_tgt^-1 T_src, sampled at n waypoints.

Generic over any segmenter: training datasets, policies and analyses call these with a demo and
an `InteractionSegment` (whose [t_start, t_goal] some segmenter found).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from foci_core.errors import DataFileError
from foci_core.geometry.se3 import Pose, resample_poses
from foci_core.types import GRIPPER, Demo, InteractionSegment


def object_track(demo: Demo, name: str) -> Pose:
    """The per-step world poses of `name` (GRIPPER: the TCP), with a clear error when absent."""
    if name != GRIPPER and name not in demo.object_poses:
        known = ", ".join(sorted(demo.object_poses)) or "none"
        raise DataFileError(
            f"demo {demo.task} seed {demo.seed} records no poses of '{name}'; objects recorded: {known}"
        )
    return demo.source_poses(name)


def relative_track(demo: Demo, source: str, target: str) -> Pose:
    """(T,) source pose in the target's frame at every step: T_tgt^-1 T_src."""
    return object_track(demo, target).inv() @ object_track(demo, source)


def relative_waypoints(demo: Demo, segment: InteractionSegment, n: int) -> Pose:
    """(n,) T_rel at n times spread uniformly over [t_start, t_goal] (both ends included).

    Fractional times are filled by SE(3) interpolation (linear translation, slerp rotation) of
    the relative poses of the neighbouring frames. For a GOI the source is the gripper (TCP).
    """
    if n < 1:
        raise ValueError(f"need at least one waypoint, got n={n}")
    if not 0 <= segment.t_start <= segment.t_goal < demo.length:
        raise DataFileError(
            f"segment [{segment.t_start}, {segment.t_goal}] of subtask "
            f"{segment.subtask_index} lies outside demo {demo.task} seed {demo.seed} "
            f"(0..{demo.length - 1})"
        )
    track = relative_track(demo, segment.source, segment.target)
    return resample_poses(track, n, segment.t_start, segment.t_goal)


def world_waypoints(poses: Pose, n: int, start: int, end: int) -> Pose:
    """(n,) world poses resampled uniformly over [start, end] of a (T,) pose track."""
    return resample_poses(poses, n, start, end)


def with_waypoints(demo: Demo, segments: list[InteractionSegment], n: int) -> list[InteractionSegment]:
    """Copies of `segments` with `rel_poses` filled by `relative_waypoints`."""
    return [dataclasses.replace(s, rel_poses=relative_waypoints(demo, s, n)) for s in segments]


def waypoint_times(segment: InteractionSegment, n: int) -> np.ndarray:
    """The (fractional) demo steps at which `relative_waypoints` samples."""
    if n == 1:
        return np.array([float(segment.t_goal)])
    return np.linspace(float(segment.t_start), float(segment.t_goal), n)
