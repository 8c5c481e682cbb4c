"""`foci segment`, `foci analyze variance|intervals`, `foci calibrate penalty|sweep` on a demo file of
synthetic demos (written with `foci_core.data.demofile`)."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from foci_core import hookimpl
from foci_core.data import demofile
from foci_segmentation.synthetic import TASK, synthetic_demos


class _SyntheticTask:
    @hookimpl
    def foci_register_task(self, register):
        register(TASK, simulator="none")


@pytest.fixture
def cli(monkeypatch):
    from foci_cli.app import app
    from foci_core.plugins import registry

    monkeypatch.setenv("FOCI_PLUGINS", "segmentation")
    monkeypatch.setattr(registry, "_CACHED", registry.load_registry(extra_plugins=[_SyntheticTask()]))
    runner = CliRunner()
    return lambda *args: runner.invoke(app, list(args))


@pytest.fixture(scope="module")
def demo_file(tmp_path_factory):
    demos, truth = synthetic_demos(8, seed=5)
    path = tmp_path_factory.mktemp("demos") / "synthetic.h5"
    demofile.write_demos(path, demos, env_info={"env_id": TASK.env_id, "task": TASK.name}, versions={})
    return path, truth


def test_segment_json_and_plot(cli, demo_file, tmp_path):
    path, truth = demo_file
    png = tmp_path / "seg.png"
    result = cli("segment", str(path), "--json", "--plot", str(png))
    assert result.exit_code == 0, result.output
    data = json.loads(result.output)
    assert data["params"]["penalty"] == 0.6 and len(data["demos"]) == 8
    for d, t in zip(data["demos"], truth):
        starts = [s["t_start"] for s in d["segments"]]
        assert all(abs(a - b) <= 2 for a, b in zip(starts, t.onsets))
        assert [s["t_goal"] for s in d["segments"]] == list(t.goals)
    assert png.stat().st_size > 10_000


def test_segment_table_fixed_and_settings(cli, demo_file):
    path, _ = demo_file
    result = cli("segment", str(path), "--segmenter", "fixed20", "--demo", "1", "--json")
    assert result.exit_code == 0, result.output
    segs = json.loads(result.output)["demos"][0]["segments"]
    assert [s["length"] for s in segs] == [20, 20]
    result = cli("segment", str(path), "--set", "penalty=1e6", "--json")
    assert all(s["change_points"] == [] for d in json.loads(result.output)["demos"] for s in d["segments"])
    table = cli("segment", str(path), "--demo", "0")
    assert table.exit_code == 0 and "GOI" in table.output and "OOI" in table.output


def test_user_mistakes_exit_2(cli, demo_file, tmp_path):
    path, _ = demo_file
    for args, words in [
        ((str(tmp_path / "missing.h5"),), "no such demo file"),
        ((str(path), "--segmenter", "pelt", "--set", "penalty=-2"), "parameter penalty"),
        ((str(path), "--segmenter", "fixed5"), "unknown segmenter 'fixed5'"),
        ((str(path), "--demo", "99"), "--demo 99"),
    ]:
        result = cli("segment", *args)
        assert result.exit_code == 2, (args, result.output)
        assert words in result.output


def test_analyze_variance_and_intervals(cli, demo_file):
    path, truth = demo_file
    result = cli("analyze", "variance", str(path), "--json")
    assert result.exit_code == 0, result.output
    report = json.loads(result.output)["reports"][0]
    assert report["demos"] == 8
    for kind in ("GOI", "OOI"):
        assert report["kinds"][kind]["translation_reduction_pct"] > 90
    table = cli("analyze", "variance", str(path))
    assert table.exit_code == 0 and "full" in table.output
    result = cli("analyze", "intervals", str(path), "--json", "--segmenter", "fixed10")
    kinds = json.loads(result.output)["reports"][0]["kinds"]
    assert kinds["GOI"]["mean"] == 10 and kinds["GOI"]["std"] == 0


def test_calibrate_penalty(cli, demo_file, tmp_path):
    path, _ = demo_file
    png = tmp_path / "cal.png"
    result = cli("calibrate", "penalty", str(path), "--json", "--plot", str(png))
    assert result.exit_code == 0, result.output
    data = json.loads(result.output)
    assert data["parameter"] == "penalty" and data["segmenter"] == "pelt"
    assert data["values"] == [round(0.1 * i, 1) for i in range(11)]
    assert data["best_value"] in data["values"] and data["best_value"] > 0
    assert png.stat().st_size > 10_000
    assert data["in_use"] == {"value": 0.6, "from": "pelt's default"}
    bad = cli("calibrate", "penalty", str(path), "--length-term", "shortest")
    assert bad.exit_code == 2 and "completeness" in bad.output


def test_calibrate_marks_the_penalty_a_recipe_uses(demo_file, tmp_path, monkeypatch):
    """The table and the figure mark the penalty the given recipe segments with (a full recipe,
    validated with every installed plugin, as `foci run` would)."""
    from foci_cli.app import app
    from foci_core.plugins import registry

    monkeypatch.delenv("FOCI_PLUGINS", raising=False)
    monkeypatch.setattr(registry, "_CACHED", registry.load_registry(extra_plugins=[_SyntheticTask()]))
    path, _ = demo_file
    recipe = tmp_path / "r.yaml"
    recipe.write_text("name: r\nsegmenter: {type: pelt, penalty: 0.3}\n")
    png = tmp_path / "cal.png"
    shown = CliRunner().invoke(app, ["calibrate", "penalty", str(path), "--recipe", str(recipe), "--plot", str(png)])
    assert shown.exit_code == 0, shown.output
    marked = [line for line in shown.output.splitlines() if "in use" in line and line.startswith("│")]
    assert len(marked) == 1 and marked[0].split("│")[1].strip() == "0.3"
    assert f"in use: 0.3 ({recipe})" in shown.output
    recipe.write_text("name: r\nsegmenter: {type: fixed, frames: 5}\n")
    other = CliRunner().invoke(app, ["calibrate", "penalty", str(path), "--recipe", str(recipe)])
    assert other.exit_code == 2 and "its segmenter is 'fixed', not 'pelt'" in other.output


def test_calibrate_sweeps_any_segmenters_parameter(cli, demo_file):
    path, _ = demo_file
    result = cli(
        "calibrate", "sweep", str(path), "--segmenter", "fixed", "--param", "frames", "--values", "5,20,40", "--json"
    )
    assert result.exit_code == 0, result.output
    data = json.loads(result.output)
    assert data["values"] == [5, 20, 40] and data["best_value"] in (5, 20, 40)
    rows = data["tasks"][0]["sweep"]
    assert [round(r["interval_frames"]) for r in rows] == [5, 20, 40]
    for args, words in [
        (("--segmenter", "fixed", "--param", "penalty", "--values", "1,2"), "has no such parameter"),
        (("--segmenter", "pelt", "--param", "penalty", "--values", "0.5"), "at least two values"),
        (("--segmenter", "pelt", "--param", "penalty", "--values", "a,b"), "give numbers"),
        (("--segmenter", "fixed", "--param", "frames", "--values", "0,5"), "parameter frames"),
    ]:
        bad = cli("calibrate", "sweep", str(path), *args)
        assert bad.exit_code == 2 and words in bad.output, (args, bad.output)
