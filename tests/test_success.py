"""One definition of a success rate's mean and spread, shared by `foci report` and the benchmarks."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from foci_core.results.success import mean_and_spread, per_run_rates

ROWS = [{"run": r, "success": s} for r, s in [(0, True), (0, True), (1, True), (1, False), (2, False), (2, False)]]


def test_the_spread_is_the_population_std_of_the_per_run_rates():
    rates = per_run_rates(ROWS)
    assert rates == [1.0, 0.5, 0.0]
    mean, spread = mean_and_spread(rates)
    assert mean == pytest.approx(0.5)
    assert spread == pytest.approx((2 * 0.25 / 3) ** 0.5)  # not the sample std, 0.5
    assert mean_and_spread([]) == (None, None)


def test_the_cross_embodiment_table_rates_as_the_report_does(tmp_path):
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "cross_embodiment.py"
    spec = importlib.util.spec_from_file_location("cross_embodiment", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    folder = tmp_path / "eval"
    folder.mkdir()
    lines = [
        {
            "task": "a",
            "seed": 10 + i,
            "run": r["run"],
            "episode": i,
            "success": r["success"],
            "failure": None if r["success"] else "planning",
            "seconds": 1.0,
        }
        for i, r in enumerate(ROWS)
    ]
    (folder / "results.jsonl").write_text("".join(json.dumps(line) + "\n" for line in lines))
    mean, spread = module._rate(module._rows(folder))
    assert (mean, spread) == pytest.approx((50.0, 100 * (2 * 0.25 / 3) ** 0.5))
