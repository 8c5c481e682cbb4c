import textwrap

import pytest
import yaml

from foci_core.errors import RecipeError
from foci_core.recipes.recipe import build_recipe, load_recipe, parse_override, template
from tests.toy_plugins import TOY_RECIPE


def write(tmp_path, data, name="r.yaml"):
    """Write a recipe; text is completed with the toy parts it leaves out (appended, so the
    line numbers of the given text stay as written)."""
    path = tmp_path / name
    if isinstance(data, str):
        given = yaml.safe_load(data) if data.strip() else {}
        rest = {
            k: v
            for k, v in TOY_RECIPE.items()
            if isinstance(given, dict) and k not in given and k not in ("name", "tasks")
        }
        text = data + (yaml.safe_dump(rest, sort_keys=False) if rest else "")
    else:
        text = yaml.safe_dump(data, sort_keys=False)
    path.write_text(text)
    return path


def error_of(path, registry, **kwargs):
    with pytest.raises(RecipeError) as info:
        load_recipe(path, registry=registry, **kwargs)
    message = str(info.value)
    assert "\n" not in message
    return message


def test_valid_recipe_resolves_defaults_and_aliases(tmp_path, toy_registry):
    data = dict(TOY_RECIPE, segmenter="window5")
    recipe = load_recipe(write(tmp_path, data), registry=toy_registry)
    assert recipe.parts["segmenter"].config.frames == 5
    assert recipe.parts["segmenter"].canonical == "window"
    resolved = recipe.resolved()
    assert resolved["segmenter"] == {"type": "window5", "frames": 5}
    assert resolved["demos"]["count"] == 1 and resolved["evaluation"]["episodes"] == 25
    assert resolved["text_encoder"] == {"type": "toy-text", "dim": 8}


def test_misspelt_plugin_names_file_key_line_and_choices(tmp_path, toy_registry):
    text = textwrap.dedent("""\
        name: toy
        tasks: [toy-stack]
        segmenter:
          type: windw
        """)
    path = write(tmp_path, text)
    message = error_of(path, toy_registry)
    assert message == (f"{path}:4: segmenter.type: unknown segmenter 'windw'; available: w, window, window5")


def test_unknown_parameter_names_the_accepted_keys(tmp_path, toy_registry):
    text = "tasks: [toy-stack]\nsegmenter:\n  type: window\n  frame: 3\n"
    path = write(tmp_path, text)
    message = error_of(path, toy_registry)
    assert message == f"{path}:4: segmenter.frame: unknown key for segmenter 'window'; accepted: frames"


def test_bad_value_names_the_value(tmp_path, toy_registry):
    path = write(tmp_path, "tasks: [toy-stack]\nsegmenter: {type: window, frames: -3}\n")
    message = error_of(path, toy_registry)
    assert message.startswith(f"{path}:2: segmenter.frames: ") and "-3" in message


def test_unknown_section_and_section_key(tmp_path, toy_registry):
    path = write(tmp_path, "tasks: [toy-stack]\nsegmentor: window\n")
    assert error_of(path, toy_registry).startswith(f"{path}:2: segmentor: unknown section; accepted: ")
    path = write(tmp_path, "tasks: [toy-stack]\ndemos:\n  count: 1\n  cuont: 2\n")
    assert error_of(path, toy_registry) == (
        f"{path}:4: demos.cuont: unknown key; accepted: count, keep_failures, max_attempts, seed, simulator"
    )


def test_unknown_task_lists_tasks(tmp_path, toy_registry):
    path = write(tmp_path, "tasks:\n  - toy-stack\n  - toy-stak\n")
    assert error_of(path, toy_registry) == f"{path}:3: tasks[1]: unknown task 'toy-stak'; available: toy-stack"


def test_not_yaml_and_not_a_mapping_and_missing(tmp_path, toy_registry):
    path = tmp_path / "broken.yaml"
    path.write_text("tasks: [toy-stack\n")
    assert error_of(path, toy_registry).startswith(f"{path}:")
    path.write_text("- a\n- b\n")
    assert "must be a mapping" in error_of(path, toy_registry)
    assert "no such recipe file" in error_of(tmp_path / "nope.yaml", toy_registry)


def test_overrides(tmp_path, toy_registry):
    path = write(tmp_path, TOY_RECIPE)
    recipe = load_recipe(path, ["segmenter.frames=12", "demos.count=3", "name=other"], registry=toy_registry)
    assert recipe.parts["segmenter"].config.frames == 12
    assert recipe.model.demos.count == 3 and recipe.name == "other"
    # a short-form part can take parameters through --set
    path = write(tmp_path, dict(TOY_RECIPE, segmenter="window"), "short.yaml")
    assert load_recipe(path, ["segmenter.frames=4"], registry=toy_registry).parts["segmenter"].config.frames == 4
    message = error_of(path, toy_registry, overrides=["segmenter.frames=zero"])
    assert message.startswith("--set segmenter.frames=zero: segmenter.frames: ")
    with pytest.raises(RecipeError, match="expected KEY.PATH=VALUE"):
        parse_override("segmenter.frames")


def test_replace_parts_drops_old_parameters(tmp_path, toy_registry):
    path = write(tmp_path, TOY_RECIPE)
    recipe = load_recipe(path, registry=toy_registry, replace_parts={"segmenter": "window5"})
    assert recipe.parts["segmenter"].config.frames == 5


def test_template_comes_from_the_registry_and_validates(toy_registry):
    data = template(toy_registry)
    assert data["tasks"] == ["toy-stack"]
    assert data["segmenter"] == {"type": "window", "frames": 15}
    recipe = build_recipe(data, "<template>", registry=toy_registry)
    assert recipe.resolved() == data


def test_missing_default_part_is_explained(tmp_path, toy_registry):
    data = dict(TOY_RECIPE)
    del data["planner"]
    message = error_of(write(tmp_path, data), toy_registry)
    assert message.endswith(
        "planner: not given, and the default planner 'fcl-rrt' is not installed; available: toy-planner"
    )


def test_a_run_folder_resumes_only_the_recipe_that_filled_it(tmp_path, toy_registry):
    from foci_core.running.runfolder import prepare_run_dir

    path = write(tmp_path, dict(TOY_RECIPE))
    out = tmp_path / "run"
    prepare_run_dir(load_recipe(path, registry=toy_registry), out)
    (out / "results.jsonl").write_text('{"task": "t", "run": 0, "seed": 1, "success": true}\n')
    # more episodes extend the results: a resume
    prepare_run_dir(load_recipe(path, ["evaluation.episodes=50"], registry=toy_registry), out)
    # another setting would mix its episodes with these: refused in one line naming the key
    other = load_recipe(path, ["evaluation.seed=70000"], registry=toy_registry)
    with pytest.raises(RecipeError, match=r"'evaluation\.seed' differs.*--fresh") as info:
        prepare_run_dir(other, out)
    assert "\n" not in str(info.value)
    assert (out / "results.jsonl").exists()  # nothing was lost by refusing
    prepare_run_dir(other, out, fresh=True)  # --fresh: the user discards them


def test_template_writes_the_honest_defaults():
    """`foci recipe template` (and a recipe leaving a part out) gets the honest choices: poses
    registered from the camera, labels from them, obstacles read off the camera; the `gt`
    estimator is the named upper bound, never a default."""
    from foci_core.plugins.registry import get_registry

    registry = get_registry()
    data = template(registry)
    assert data["pose_estimator"]["type"] == "registration"
    assert data["policy"]["labels"] == "estimated" and data["policy"]["execution"]["planning_scene"] == "observed"
    estimator = registry.build("pose_estimator", data["pose_estimator"]["type"])
    assert not estimator.privileged_reasons()
    assert registry.build("pose_estimator", "gt").privileged_reasons()  # what the check above would catch
