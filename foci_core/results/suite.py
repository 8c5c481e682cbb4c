"""A row's averages: over the suite's tasks, and over each grounding-difficulty group (the paper's easy / hard
taxonomy)."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from foci_core.plugins.registry import get_registry
from foci_core.types import GROUNDING_DIFFICULTIES


def suite_mean(row: Mapping[str, Any]) -> float | None:
    """Mean success over the tasks a variant has results for (equal weight per task)."""
    means = [s["success_mean"] for s in row["results"]["tasks"].values() if s.get("episodes")]
    return sum(means) / len(means) if means else None


def grounding_of(tasks: Iterable[str]) -> dict[str, str]:
    """Task -> its `TaskSpec.grounding_difficulty`, for the registered ones among `tasks`."""

    registered = get_registry().tasks
    return {t: registered[t].spec.grounding_difficulty for t in tasks if t in registered}


def group_means(row: Mapping[str, Any], grounding: Mapping[str, str]) -> dict[str, float | None]:
    """Mean success over each grounding group's tasks (equal weight per task), the groups in
    GROUNDING_DIFFICULTIES' order, those without tasks left out: the paper reports its
    RLBench-18 so (easy 79.6 %, hard 7.8 %)."""

    out: dict[str, float | None] = {}
    for group in GROUNDING_DIFFICULTIES:
        members = [t for t, g in grounding.items() if g == group and t in row["results"]["tasks"]]
        if members:
            means = [
                row["results"]["tasks"][t]["success_mean"]
                for t in members
                if row["results"]["tasks"][t].get("episodes")
            ]
            out[group] = sum(means) / len(means) if means else None
    return out
