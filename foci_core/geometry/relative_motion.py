"""Relative motion of an interaction segment: T_rel = T_tgt^-1 T_src, sampled at n waypoints.

Generic over any segmenter: training datasets, policies and analyses call these with a demo and
an `InteractionSegment` (whose [t_start, t_goal] some segmenter found).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from foci_core.errors import DataFileError
from foci_core.geometry.se3 import Pose, resample_poses
from foci_core.types import GRIPPER, Demo, InteractionSegment, TaskSpec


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


def segments_digest(record: Any) -> str:
    """A short digest of a segments record's segments (`demos`): a checkpoint trained on other
    segments (a record edited since) is trained again."""
    text = json.dumps(record.get("demos") if isinstance(record, Mapping) else None, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def read_segments(
    path: Path, record: Mapping[str, Any], task: TaskSpec, demos: list[Demo]
) -> dict[int, list[InteractionSegment]] | None:
    """The segments of the record `path` holds (`record`, read from it) as demo seed -> one
    segment per subtask, or None where the policy learns without segments. A record edited by
    hand is what the policy learns by, as long as each segment fits the task and its demo;
    else a DataFileError naming the file, the demo and the subtask."""
    entries = record.get("demos")
    if entries is None:
        return None
    lengths = {int(d.seed): d.length for d in demos}
    again = "fix it, or run the 'segments' stage with --fresh to make it again"
    if not isinstance(entries, list):
        raise DataFileError(f"{path}: 'demos' must be a list of {{seed, segments}} (or null); {again}")
    out: dict[int, list[InteractionSegment]] = {}
    for number, entry in enumerate(entries):
        seed = entry.get("seed") if isinstance(entry, dict) else None
        if not _is_int(seed) or seed not in lengths or seed in out:
            raise DataFileError(
                f"{path}: demos[{number}] names seed {seed!r}, which is not a demo of the file's demos "
                f"(seeds {sorted(lengths)}) or is named twice; {again}"
            )
        segments = entry.get("segments")
        if not isinstance(segments, list) or len(segments) != len(task.subtasks):
            count = len(segments) if isinstance(segments, list) else "no list of"
            raise DataFileError(
                f"{path}: demo seed {seed} has {count} segments; task '{task.name}' has "
                f"{len(task.subtasks)} subtasks, one segment each; {again}"
            )
        out[seed] = [_segment(path, seed, i, s, task, lengths[seed], again) for i, s in enumerate(segments)]
    return out


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _segment(
    path: Path, seed: int, index: int, data: Any, task: TaskSpec, length: int, again: str
) -> InteractionSegment:
    where = f"{path}: demo seed {seed}, subtask {index}"
    try:
        if not all(_is_int(data[k]) for k in ("subtask", "t_start", "t_goal")):
            raise TypeError("subtask, t_start and t_goal must be whole numbers")
        segment = InteractionSegment.from_dict(data)
    except (KeyError, TypeError, ValueError) as exc:
        raise DataFileError(f"{where}: not a segment ({exc}); {again}") from None
    sub = task.subtasks[index]
    expected = (index, sub.kind, sub.source, sub.target)
    if (segment.subtask_index, segment.kind, segment.source, segment.target) != expected:
        raise DataFileError(
            f"{where}: names subtask {segment.subtask_index} ({segment.kind.value}, {segment.source} -> "
            f"{segment.target}); the task's is subtask {index} ({sub.kind.value}, {sub.source} -> "
            f"{sub.target}); {again}"
        )
    if not 0 <= segment.t_start <= segment.t_goal < length:
        raise DataFileError(
            f"{where}: [{segment.t_start}, {segment.t_goal}] is not an interval of the demo's steps "
            f"0..{length - 1} (t_start <= t_goal); {again}"
        )
    return segment
