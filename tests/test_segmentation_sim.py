"""Segments of real ManiSkill expert demos vary less across demos than the full trajectories.

Needs the simulator plugin, its scripted experts and a Vulkan device; skipped with the reason
otherwise. 6 successful expert demos each of peg-insertion and stack-cube: enough for the
comparison, and each demo more costs the suite seconds."""

from __future__ import annotations

import pytest

from foci_segmentation.analysis import variability
from foci_segmentation.segmenters import PeltSegmenter
from tests.conftest import simulator_or_skip

pytestmark = [pytest.mark.sim, pytest.mark.slow]

TASKS = ("peg-insertion", "stack-cube")
DEMOS = 6
MAX_SEEDS = 10


@pytest.fixture(scope="module")
def expert_demos():
    from foci_core.plugins.registry import get_registry

    registry = get_registry()
    sim = simulator_or_skip(TASKS)
    out = {}
    for name in TASKS:
        spec = registry.task(name).spec
        demos = []
        for seed in range(MAX_SEEDS):
            demo = sim.expert_demo(spec, seed)
            if demo.success:
                demos.append(demo)
            if len(demos) == DEMOS:
                break
        if len(demos) < DEMOS:
            pytest.fail(f"the {name} expert succeeded only {len(demos)} times in {MAX_SEEDS} seeds")
        out[name] = (spec, demos)
    return out


@pytest.mark.parametrize("task", TASKS)
def test_segments_vary_less_than_full_trajectories(expert_demos, task):
    spec, demos = expert_demos[task]
    report = variability(demos, spec, PeltSegmenter())
    full = report["full"]
    assert full["translation_cm"] > 1.0  # the scenes do differ
    for row in report["subtasks"]:
        assert row["translation_cm"] < full["translation_cm"], row
        if row["rotation_deg"] is not None:
            assert row["rotation_deg"] < full["rotation_deg"], row
        assert 0 < row["interval_mean"]
    for kind in ("GOI", "OOI"):
        assert report["kinds"][kind]["translation_reduction_pct"] > 0
