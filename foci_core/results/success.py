"""Success over runs: one definition of a rate's mean and spread for every table of the project.

A variant's success on a task is the mean over its evaluation runs of each run's success rate,
and "±" is the population standard deviation of those per-run rates (the runs are all there
are, not a sample of a larger set), as every results page and benchmark prints it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any


def per_run_rates(rows: Iterable[Mapping[str, Any]]) -> list[float]:
    """Each run's success rate (0..1), in run order, from episode rows with `run` and `success`."""
    runs: dict[int, list[bool]] = {}
    for row in rows:
        runs.setdefault(int(row["run"]), []).append(bool(row["success"]))
    return [sum(v) / len(v) for _, v in sorted(runs.items())]


def mean_and_spread(rates: list[float]) -> tuple[float | None, float | None]:
    """Mean and population standard deviation of per-run rates; (None, None) without runs, so
    that JSON output never holds NaN."""
    if not rates:
        return None, None
    mean = sum(rates) / len(rates)
    return mean, math.sqrt(sum((x - mean) ** 2 for x in rates) / len(rates))
