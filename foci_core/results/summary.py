"""A run's results.json: per task, the success mean and spread over runs, the failures by category and the
episode and warm-up seconds, from its results rows."""

from __future__ import annotations

from typing import Any

from foci_core.recipes.recipe import Recipe
from foci_core.results.success import mean_and_spread, per_run_rates


def summarise(
    rows: list[dict[str, Any]],
    recipe: Recipe,
    warmups: list[dict[str, Any]] | None = None,
    failed: dict[str, str] | None = None,
) -> dict[str, Any]:
    """Success mean and std over runs, per task, failure counts by category, and the seconds
    of the episodes and of the simulator warm-ups (kept apart)."""
    tasks: dict[str, Any] = {}
    for name in recipe.model.tasks:
        mine = [r for r in rows if r["task"] == name]
        per_run = per_run_rates(mine)
        mean, std = mean_and_spread(per_run)
        failures: dict[str, int] = {}
        for r in mine:
            if not r["success"]:
                key = r.get("failure") or "unknown"
                failures[key] = failures.get(key, 0) + 1
        seconds = sorted(float(r.get("seconds", 0.0)) for r in mine)
        warm = [float(w["seconds"]) for w in warmups or [] if w.get("task") == name]
        tasks[name] = {
            "episodes": len(mine),
            "runs": len(per_run),
            "success_per_run": per_run,
            "success_mean": mean,
            "success_std": std,
            "failures": failures,
            "episode_seconds_median": seconds[len(seconds) // 2] if seconds else None,
            "warmup_seconds": warm,
            **({"failed": failed[name]} if failed and name in failed else {}),
        }
    return {"recipe": recipe.name, "tasks": tasks}
