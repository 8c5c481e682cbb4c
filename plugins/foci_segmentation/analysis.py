"""Analyses over a set of demos of one task: trajectory variability and interval lengths.

`variability`: the paper's table of cross-demonstration trajectory variability: the std of the
full TCP trajectories (world frame, n waypoints over the whole demo) against that of each
subtask's segment expressed as T_rel = T_tgt^-1 T_src (GOI: the gripper in the object's frame;
OOI: the held object in the target's frame), n waypoints over [t_s, t_g], and the reduction in %.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from typing import Any

import numpy as np

from foci_core.errors import DataFileError
from foci_core.geometry.relative_motion import relative_waypoints, world_waypoints
from foci_core.parts.interfaces import Segmenter
from foci_core.types import Demo, InteractionKind, InteractionSegment, TaskSpec

from .spread import Spread, relative_spread, trajectory_spread
from .subtasks import subtask_windows

WAYPOINTS = 50


def segment_all(demos: Sequence[Demo], task: TaskSpec, segmenter: Segmenter) -> list[list[InteractionSegment]]:
    return [segmenter.segment(d, task) for d in demos]


def _check_demos(demos: Sequence[Demo], task: TaskSpec, at_least: int) -> None:
    if len(demos) < at_least:
        raise DataFileError(f"task {task.name}: this analysis needs at least {at_least} demos, got {len(demos)}")
    other = {d.task for d in demos} - {task.name}
    if other:
        raise DataFileError(f"demos of task(s) {sorted(other)} given for task {task.name}")


def _reduction(full: float | None, part: float | None) -> float | None:
    if full is None or part is None or full <= 0:
        return None
    return round(100.0 * (full - part) / full, 2)


def full_spread(demos: Sequence[Demo], n: int = WAYPOINTS) -> Spread:
    return trajectory_spread([world_waypoints(d.tcp_poses, n, 0, d.length - 1) for d in demos])


def segment_spreads(
    demos: Sequence[Demo], task: TaskSpec, segments: Sequence[Sequence[InteractionSegment]], n: int = WAYPOINTS
) -> list[Spread]:
    """One spread per subtask, over the demos' relative segment trajectories."""
    out = []
    for i, sub in enumerate(task.subtasks):
        rel = [relative_waypoints(d, segs[i], n) for d, segs in zip(demos, segments)]
        out.append(relative_spread(rel, task.symmetries.get(sub.source), task.symmetries.get(sub.target)))
    return out


def _mean(values: list[float | None]) -> float | None:
    known = [v for v in values if v is not None]
    return float(np.mean(known)) if known else None


def variability(demos: Sequence[Demo], task: TaskSpec, segmenter: Segmenter, n: int = WAYPOINTS) -> dict[str, Any]:
    """Full-trajectory vs per-subtask segment spread, and the mean per interaction kind."""
    _check_demos(demos, task, 2)
    segments = segment_all(demos, task, segmenter)
    full = full_spread(demos, n)
    spreads = segment_spreads(demos, task, segments, n)
    rows = []
    for i, (sub, s) in enumerate(zip(task.subtasks, spreads)):
        lengths = [segs[i].length for segs in segments]
        rows.append(
            {
                "subtask": i,
                "kind": sub.kind.value,
                "source": sub.source,
                "target": sub.target,
                **s.to_dict(),
                "translation_reduction_pct": _reduction(full.translation_cm, s.translation_cm),
                "rotation_reduction_pct": _reduction(full.rotation_deg, s.rotation_deg),
                "interval_mean": round(float(np.mean(lengths)), 2),
            }
        )
    kinds = {}
    for kind in InteractionKind:
        mine = [r for r in rows if r["kind"] == kind.value]
        if not mine:
            continue
        t = _mean([r["translation_cm"] for r in mine])
        r_ = _mean([r["rotation_deg"] for r in mine])
        kinds[kind.value] = {
            "translation_cm": None if t is None else round(t, 4),
            "rotation_deg": None if r_ is None else round(r_, 4),
            "translation_reduction_pct": _reduction(full.translation_cm, t),
            "rotation_reduction_pct": _reduction(full.rotation_deg, r_),
        }
    return {
        "task": task.name,
        "demos": len(demos),
        "waypoints": n,
        "segmenter": segments[0][0].segmenter,
        "full": full.to_dict(),
        "kinds": kinds,
        "subtasks": rows,
    }


def intervals(demos: Sequence[Demo], task: TaskSpec, segmenter: Segmenter) -> dict[str, Any]:
    """Interval length (t_g - t_s, frames) mean and std per subtask kind, also as a fraction of
    the subtask's window (from the previous subtask's end)."""
    _check_demos(demos, task, 1)
    lengths: dict[str, list[int]] = defaultdict(list)
    fractions: dict[str, list[float]] = defaultdict(list)
    name = ""
    for d in demos:
        windows = subtask_windows(d, task)
        for seg, w in zip(segmenter.segment(d, task), windows):
            name = seg.segmenter
            lengths[seg.kind.value].append(seg.length)
            fractions[seg.kind.value].append(seg.length / max(w.goal - w.start, 1))
    kinds = {
        k: {
            "count": len(v),
            "mean": round(float(np.mean(v)), 3),
            "std": round(float(np.std(v)), 3),
            "min": int(np.min(v)),
            "max": int(np.max(v)),
            "fraction_mean": round(float(np.mean(fractions[k])), 4),
            "fraction_std": round(float(np.std(fractions[k])), 4),
        }
        for k, v in lengths.items()
    }
    return {"task": task.name, "demos": len(demos), "segmenter": name, "kinds": kinds}
