"""Recipes compose (`base:`), and `foci recipe show` says where every value came from."""

from __future__ import annotations

import json
import textwrap

import pytest
import yaml
from typer.testing import CliRunner

import foci_core.plugins.registry as registry_module
from foci_core.errors import RecipeError
from foci_core.recipes.recipe import load_recipe
from tests.toy_plugins import TOY_RECIPE

SUITE = textwrap.dedent("""\
    # every part of the toy suite, shared by its task recipes
    name: suite
    seed: 3
    tasks: [toy-stack]
    demos: {count: 1, seed: 0}
    evaluation:
      episodes: 4
      runs: 2
      seed: 10000
    simulator: toy-sim
    segmenter: {type: window, frames: 10}
    pose_estimator: toy-gt
    pointcloud_encoder: toy-points
    text_encoder: {type: toy-text, dim: 6}
    goal_head: toy-head
    planner: toy-planner
    embodiment: toy-gripper
    policy: toy-policy
    grounding: toy-ground
    """)


def write(folder, name, text):
    path = folder / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(textwrap.dedent(text))
    return path


@pytest.fixture
def suite(tmp_path):
    return write(tmp_path, "suite.yaml", SUITE)


def test_a_task_recipe_states_only_what_differs(tmp_path, suite, toy_registry):
    task = write(
        tmp_path,
        "stack.yaml",
        """\
        base: suite.yaml
        evaluation: {episodes: 6}
        segmenter: {frames: 12}
        """,
    )
    recipe = load_recipe(task, registry=toy_registry)
    assert recipe.name == "stack"  # a base's name is not inherited: the file names the recipe
    assert recipe.model.seed == 3 and recipe.model.evaluation.episodes == 6
    assert recipe.model.evaluation.runs == 2 and recipe.model.evaluation.seed == 10000
    assert recipe.parts["segmenter"].config.frames == 12
    assert recipe.parts["text_encoder"].config.dim == 6
    sources = recipe.sources()
    assert sources["evaluation.episodes"] == f"{task}:2"
    assert sources["evaluation.runs"] == f"{suite}:8"
    assert sources["segmenter.frames"] == f"{task}:3"
    assert sources["segmenter.type"] == f"{suite}:11"
    assert sources["text_encoder.dim"] == f"{suite}:14"
    assert sources["name"] == f"{task} (its file name)"
    assert sources["demos.max_attempts"] == "default"
    assert recipe.raw.files == [str(task), str(suite)]


def test_bases_apply_in_order_and_a_changed_part_type_starts_afresh(tmp_path, suite, toy_registry):
    write(tmp_path, "fast.yaml", "evaluation: {episodes: 2}\nsegmenter: window5\n")
    task = write(
        tmp_path,
        "sub/task.yaml",
        """\
        base: [../suite.yaml, ../fast.yaml]
        name: task
        """,
    )
    recipe = load_recipe(task, ["evaluation.runs=1"], registry=toy_registry)
    assert recipe.model.evaluation.episodes == 2 and recipe.model.evaluation.runs == 1
    # fast.yaml names another segmenter: suite's `frames: 10` belonged to `window`, not `window5`
    assert recipe.parts["segmenter"].name == "window5" and recipe.parts["segmenter"].config.frames == 5
    sources = recipe.sources()
    assert sources["evaluation.runs"] == "--set evaluation.runs=1"
    assert sources["segmenter.frames"] == "alias 'window5' of segmenter 'window'"
    assert sources["evaluation.episodes"] == f"{tmp_path / 'fast.yaml'}:1"


def test_a_base_chain_resolves_recursively(tmp_path, suite, toy_registry):
    write(tmp_path, "mid.yaml", "base: suite.yaml\nseed: 9\n")
    task = write(tmp_path, "leaf.yaml", "base: mid.yaml\nevaluation: {runs: 5}\n")
    recipe = load_recipe(task, registry=toy_registry)
    assert (recipe.model.seed, recipe.model.evaluation.runs, recipe.model.evaluation.episodes) == (9, 5, 4)


def test_composition_mistakes_name_the_file_and_line(tmp_path, suite, toy_registry):
    missing = write(tmp_path, "a.yaml", "name: a\nbase: nope.yaml\n")
    with pytest.raises(RecipeError, match=rf"^{missing}:2: base: no such recipe file .*nope\.yaml$"):
        load_recipe(missing, registry=toy_registry)
    loop = write(tmp_path, "loop.yaml", "base: loop2.yaml\n")
    write(tmp_path, "loop2.yaml", "base: loop.yaml\n")
    with pytest.raises(RecipeError, match=r"includes itself \(loop\.yaml -> loop2\.yaml -> loop\.yaml\)"):
        load_recipe(loop, registry=toy_registry)
    odd = write(tmp_path, "odd.yaml", "base: 5\n")
    with pytest.raises(RecipeError, match=rf"^{odd}:1: base: expected a recipe file name"):
        load_recipe(odd, registry=toy_registry)
    # a mistake inside the base is reported at the base's own line
    bad_base = write(tmp_path, "bad-base.yaml", SUITE.replace("frames: 10", "frames: -1"))
    child = write(tmp_path, "child.yaml", "base: bad-base.yaml\n")
    with pytest.raises(RecipeError, match=rf"^{bad_base}:11: segmenter\.frames: "):
        load_recipe(child, registry=toy_registry)


def test_recipe_show_prints_each_value_with_its_source(tmp_path, suite, toy_registry, monkeypatch):
    from foci_cli.app import app

    monkeypatch.setattr(registry_module, "_CACHED", toy_registry)
    task = write(tmp_path, "stack.yaml", "base: suite.yaml\nsegmenter: {frames: 12}\n")
    result = CliRunner().invoke(app, ["recipe", "show", str(task), "--set", "seed=4"])
    assert result.exit_code == 0, result.output
    lines = result.stdout.splitlines()
    assert lines[0] == f"# {task} (bases: {suite})"
    frames = next(line for line in lines if line.strip().startswith("frames:"))
    assert frames.split("#")[0].strip() == "frames: 12" and frames.endswith(f"# {task}:2")
    seed = next(line for line in lines if line.startswith("seed:"))
    assert seed.endswith("# --set seed=4")
    assert any(line.strip().startswith("max_attempts: 20") and line.endswith("# default") for line in lines)
    # the YAML part of the output is the resolved recipe
    shown = yaml.safe_load("\n".join(line.split("  #")[0] for line in lines[1:]))
    assert shown == load_recipe(task, ["seed=4"], registry=toy_registry).resolved()
    data = json.loads(CliRunner().invoke(app, ["recipe", "show", str(task), "--json"]).stdout)
    assert data["sources"]["segmenter.frames"] == f"{task}:2" and data["files"] == [str(task), str(suite)]


def test_a_recipe_without_base_reads_as_before(tmp_path, toy_registry):
    path = tmp_path / "plain.yaml"
    path.write_text(yaml.safe_dump(TOY_RECIPE, sort_keys=False))
    assert load_recipe(path, registry=toy_registry).resolved()["segmenter"] == {"type": "window", "frames": 10}
