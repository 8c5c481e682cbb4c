"""Calibrating a segmenter parameter once for all tasks: the PELT penalty beta in the paper
(appendix, "Choice of Interaction Segment Parameter"), or any numeric parameter of any segmenter.

For each task and each value of the sweep (beta below), the demos are segmented and three terms
measured: the segments' cross-demo translation std and rotation std (mean over subtasks, see
`spread`) and the normalised interval length (t_g - t_s over the subtask's window, mean over
demos and subtasks). Per task, each term is min-max normalised over the sweep, the terms are
summed and the sum is min-max normalised again to [0, 1]; the per-task scores are averaged over
tasks and the value with the lowest mean score wins (the first of the sweep on ties). A term
that is undefined for a task (rotation under a continuous symmetry) is left out of that task's sum.

The length term: the paper balances "interaction completeness against trajectory compactness".
Both variance terms fall as beta falls (shorter segments), so a length term that also falls with
beta ("compactness": + normalised length) makes beta = 0 win whatever the demos, with segments
of `min_size` frames. The default ("completeness") therefore scores the missing length,
1 - normalised length, which is the term that opposes the variances; "compactness" keeps the
literal sum.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from foci_core.parts.interfaces import Segmenter
from foci_core.types import Demo, TaskSpec

from .analysis import WAYPOINTS, segment_all, segment_spreads
from .config import PeltConfig
from .segmenters import PeltSegmenter
from .subtasks import subtask_windows

DEFAULT_BETAS = tuple(round(0.1 * i, 1) for i in range(11))


def _normalise(values: Sequence[float | None]) -> np.ndarray | None:
    if any(v is None for v in values):
        return None
    x = np.asarray(values, dtype=np.float64)
    span = x.max() - x.min()
    return np.zeros_like(x) if span < 1e-12 else (x - x.min()) / span


LENGTH_TERMS = ("completeness", "compactness")


def pelt_penalty(base: PeltConfig | None = None) -> Callable[[float], Segmenter]:
    """The segmenter at each value of a sweep: PELT with that penalty, other settings from `base`."""
    base = base or PeltConfig()
    return lambda beta: PeltSegmenter(base.model_copy(update={"penalty": float(beta)}))


def sweep_task(
    demos: Sequence[Demo],
    task: TaskSpec,
    values: Sequence[float],
    segmenter_at: Callable[[float], Segmenter],
    n: int = WAYPOINTS,
    length_term: str = "completeness",
    progress: Callable[[], None] | None = None,
) -> dict[str, Any]:
    windows = [subtask_windows(d, task) for d in demos]
    rows = []
    for value in values:
        segments = segment_all(demos, task, segmenter_at(value))
        spreads = segment_spreads(demos, task, segments, n)
        rot = [s.rotation_deg for s in spreads if s.rotation_deg is not None]
        frac = [
            seg.length / max(w.goal - w.start, 1) for segs, ws in zip(segments, windows) for seg, w in zip(segs, ws)
        ]
        rows.append(
            {
                "value": value,
                "translation_cm": float(np.mean([s.translation_cm for s in spreads])),
                "rotation_deg": float(np.mean(rot)) if rot else None,
                "interval_fraction": float(np.mean(frac)),
                "interval_frames": float(np.mean([seg.length for segs in segments for seg in segs])),
            }
        )
        if progress is not None:
            progress()
    terms = [t for t in (_normalise([r[k] for r in rows]) for k in ("translation_cm", "rotation_deg")) if t is not None]
    length = _normalise([r["interval_fraction"] for r in rows])
    terms.append(1.0 - length if length_term == "completeness" else length)
    score = _normalise(list(np.sum(terms, axis=0)))
    for r, s in zip(rows, score):
        r["score"] = float(s)
    return {"task": task.name, "demos": len(demos), "sweep": rows}


def calibrate(
    groups: Sequence[tuple[TaskSpec, Sequence[Demo]]],
    values: Sequence[float] = DEFAULT_BETAS,
    segmenter_at: Callable[[float], Segmenter] | None = None,
    n: int = WAYPOINTS,
    length_term: str = "completeness",
    progress: Callable[[], None] | None = None,
    parameter: str = "penalty",
) -> dict[str, Any]:
    """Sweep `parameter` over `values` (in the given order: ties go to the first), with
    `segmenter_at(value)` the segmenter at each value (default: PELT's penalty)."""
    if length_term not in LENGTH_TERMS:
        raise ValueError(f"length_term must be one of {LENGTH_TERMS}, got {length_term!r}")
    segmenter_at = segmenter_at or pelt_penalty()
    tasks = [sweep_task(demos, task, values, segmenter_at, n, length_term, progress) for task, demos in groups]
    mean = np.mean([[r["score"] for r in t["sweep"]] for t in tasks], axis=0)
    best = int(np.argmin(mean))  # argmin returns the first of equal minima
    return {
        "parameter": parameter,
        "values": list(values),
        "length_term": length_term,
        "mean_score": [round(float(m), 4) for m in mean],
        "best_value": values[best],
        "tasks": tasks,
    }


def value_in_use(segmenter: str, parameter: str, recipe: str | None = None) -> dict[str, Any]:
    """The value of `parameter` a run would segment with: the recipe's (`recipe`, a recipe file,
    whose segmenter must be `segmenter`), else the segmenter's default (what a recipe that does
    not set it gets). A calibration figure marks it beside the sweep's best."""
    from foci_core.errors import FociError
    from foci_core.plugins.registry import get_registry
    from foci_core.recipes.recipe import load_recipe

    spec, preset = get_registry().resolve("segmenter", segmenter)
    if recipe is None:
        value = preset.get(parameter, spec.config_class.model_fields[parameter].default)
        return {"value": value, "from": f"{segmenter}'s default"}
    choice = load_recipe(recipe).parts["segmenter"]
    if choice.canonical != spec.name:
        raise FociError(
            f"--recipe {recipe}: its segmenter is '{choice.name}', not '{segmenter}'; give a recipe "
            f"that segments with '{segmenter}', or leave --recipe out"
        )
    return {"value": getattr(choice.config, parameter), "from": str(recipe)}
