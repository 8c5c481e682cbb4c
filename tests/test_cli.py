"""The CLI through typer's runner (toy registry) and through real subprocesses of `foci`."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

import foci_core.plugins.registry as registry_module
from foci_cli.app import app
from tests.toy_plugins import TOY_RECIPE

runner = CliRunner()
ROOT = Path(__file__).resolve().parents[1]
FOCI = shutil.which("foci", path=str(Path(sys.executable).parent)) or "foci"


@pytest.fixture
def toy_cli(toy_registry, monkeypatch):
    monkeypatch.setattr(registry_module, "_CACHED", toy_registry)
    return toy_registry


def test_version():
    result = runner.invoke(app, ["--version"])
    assert result.exit_code == 0 and result.stdout.startswith("foci ")


def test_plugins_json_lists_every_kind(toy_cli):
    result = runner.invoke(app, ["plugins", "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert {p["kind"] for p in data["plugins"]} == set(data["kinds"])
    window = next(p for p in data["plugins"] if p["name"] == "window")
    assert window["aliases"] == {"w": {}, "window5": {"frames": 5}}
    assert window["distribution"] == "(local)"


def test_plugins_kind_filter_and_table(toy_cli):
    result = runner.invoke(app, ["plugins", "--kind", "segmenter", "--json"])
    assert [p["name"] for p in json.loads(result.stdout)["plugins"]] == ["window"]
    result = runner.invoke(app, ["plugins"])
    assert result.exit_code == 0 and "toy-planner" in result.stdout
    result = runner.invoke(app, ["plugins", "--kind", "segmentor"])
    assert result.exit_code == 2 and "unknown kind 'segmentor'" in result.output


def test_tasks(toy_cli):
    data = json.loads(runner.invoke(app, ["tasks", "--json"]).stdout)
    task = data["tasks"][0]
    assert task["name"] == "toy-stack" and [s["kind"] for s in task["subtasks"]] == ["GOI", "OOI"]
    assert "toy-stack" in runner.invoke(app, ["tasks"]).stdout


def test_recipe_validate_and_template(toy_cli, tmp_path):
    path = tmp_path / "toy.yaml"
    path.write_text(yaml.safe_dump(TOY_RECIPE))
    # the toy registry's encoder, head, planner and policy are listed, not buildable: --no-build
    result = runner.invoke(
        app, ["recipe", "validate", str(path), "--set", "segmenter.frames=3", "--json", "--no-build"]
    )
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["recipe"]["segmenter"] == {"type": "window", "frames": 3}
    built = runner.invoke(app, ["recipe", "validate", str(path)])  # building finds the unbuildable part
    assert built.exit_code == 1 and "'toy-points'" in built.output and "a fault of that plugin" in built.output
    result = runner.invoke(app, ["recipe", "template"])
    assert result.exit_code == 0 and yaml.safe_load(result.stdout)["segmenter"]["type"] == "window"
    out = tmp_path / "t.yaml"
    assert runner.invoke(app, ["recipe", "template", "--out", str(out)]).exit_code == 0
    assert runner.invoke(app, ["recipe", "validate", str(out), "--no-build"]).exit_code == 0


def test_recipe_error_is_one_line_and_exit_2(toy_cli, tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(dict(TOY_RECIPE, segmenter={"type": "windw"}), sort_keys=False))
    result = runner.invoke(app, ["recipe", "validate", str(path)])
    assert result.exit_code == 2
    assert "Traceback" not in result.output
    assert "segmenter.type: unknown segmenter 'windw'; available: w, window, window5" in result.output


def test_run_writes_the_run_folder_even_when_a_stage_cannot_run(toy_cli, tmp_path):
    """The toy simulator cannot collect demos: `run` must stop with a clear message, not a result."""
    path = tmp_path / "toy.yaml"
    path.write_text(yaml.safe_dump(TOY_RECIPE))
    out = tmp_path / "run"
    result = runner.invoke(app, ["run", str(path), "--out", str(out), "--stage", "segments"])
    assert result.exit_code == 2, result.output
    assert "no demos for task 'toy-stack'" in result.output
    assert yaml.safe_load((out / "recipe.yaml").read_text())["segmenter"] == {"type": "window", "frames": 10}
    versions = json.loads((out / "versions.json").read_text())
    assert versions["plugins"]["segmenter"] == {"name": "window", "distribution": "(local)", "version": ""}
    assert not (out / "results.json").exists()


def test_ablate_validates_every_variant_first(toy_cli, tmp_path):
    path = tmp_path / "toy.yaml"
    path.write_text(yaml.safe_dump(TOY_RECIPE))
    result = runner.invoke(
        app, ["ablate", str(path), "--segmenter", "window5", "--segmenter", "nope", "--out", str(tmp_path / "abl")]
    )
    assert result.exit_code == 2 and "unknown segmenter 'nope'" in result.output
    assert not (tmp_path / "abl").exists()


def test_overlapping_seeds_are_rejected(toy_cli, tmp_path):
    path = tmp_path / "toy.yaml"
    path.write_text(yaml.safe_dump(dict(TOY_RECIPE, evaluation={"seed": 5})))
    result = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "r")])
    assert result.exit_code == 2 and "overlaps the demo seeds" in result.output


# ------------------------------------------------------------------ real subprocesses


def run_foci(*args, env=None, check=False):
    proc = subprocess.run([FOCI, *args], capture_output=True, text=True, env=env, timeout=300)
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc


def test_installed_foci_command():
    proc = run_foci("--version", check=True)
    assert proc.stdout.strip().startswith("foci ")
    data = json.loads(run_foci("plugins", "--json", check=True).stdout)
    assert set(data["kinds"]) == set(registry_module.PART_KINDS)
    assert all(p["distribution"] for p in data["plugins"])


def test_installed_foci_rejects_misspelt_plugin(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("name: bad\nsegmenter:\n  type: pelr\n")
    proc = run_foci("recipe", "validate", str(path))
    assert proc.returncode == 2
    lines = [text_line for text_line in proc.stderr.splitlines() if text_line.strip()]
    assert len(lines) == 1, proc.stderr
    assert str(path) in lines[0] and "unknown segmenter 'pelr'; available:" in lines[0]
    assert "Traceback" not in proc.stderr + proc.stdout


def test_piped_tables_keep_their_columns():
    """Piped (not a terminal), a table is as wide as its cells, not rich's 80 columns: no cell
    is cut and each row is one line a script can split."""
    env = {k: v for k, v in __import__("os").environ.items() if k != "COLUMNS"}
    proc = run_foci("tasks", env=env, check=True)
    tasks = json.loads(run_foci("tasks", "--json", env=env, check=True).stdout)["tasks"]
    assert "…" not in proc.stdout
    rows = [line for line in proc.stdout.splitlines() if line.startswith("│")]
    assert len(rows) == sum(len(t["subtasks"]) for t in tasks)  # one line per subtask: nothing wrapped
    for task in tasks:
        for subtask in task["subtasks"]:
            assert any(subtask["instruction"] in row for row in rows), subtask["instruction"]
    assert max(len(row) for row in rows) > 80


def test_recipe_validate_builds_the_parts(tmp_path):
    """What only building a part finds (a parameter naming another part that is not installed)
    fails `foci recipe validate` in one line naming the recipe's line and part; the simulator
    is not started."""
    recipe = tmp_path / "r.yaml"
    recipe.write_text("name: r\npose_estimator: {type: noisy, base: nosuch}\n")
    proc = run_foci("recipe", "validate", str(recipe))
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert f"{recipe}:2: pose_estimator: noisy cannot be built: unknown pose_estimator 'nosuch'" in lines[0]
    recipe.write_text("name: r\n")
    proc = run_foci("recipe", "validate", str(recipe), "--set", "planner.embodiment=nosuch")
    assert proc.returncode == 2 and "planner: fcl-rrt cannot be built: unknown embodiment 'nosuch'" in proc.stderr
    assert run_foci("recipe", "validate", str(recipe)).returncode == 0
