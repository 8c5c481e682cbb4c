"""Every recipe shipped in recipes/ validates against the installed plugins."""

from pathlib import Path

import pytest

from foci_core.recipe import load_recipe

RECIPES = sorted((Path(__file__).resolve().parents[1] / "recipes").glob("*.yaml"))


def test_there_is_a_quickstart_and_a_recipe_per_task():
    from foci_core.registry import get_registry

    names = {p.stem for p in RECIPES}
    assert "quickstart" in names
    assert set(get_registry().tasks) <= names


@pytest.mark.parametrize("path", RECIPES, ids=lambda p: p.stem)
def test_recipe_validates(path):
    recipe = load_recipe(path)
    assert recipe.model.tasks
    assert recipe.model.evaluation.seed >= recipe.model.demos.seed + recipe.model.demos.count * recipe.model.demos.max_attempts


def test_each_task_recipe_is_the_suite_with_its_own_task():
    """The per-task recipes share the suite's settings: each is `base: suite.yaml`, and every value
    it does not write itself is the suite's."""
    import yaml

    from foci_core.registry import get_registry

    folder = RECIPES[0].parent
    suite = load_recipe(folder / "suite.yaml")
    assert set(suite.model.tasks) == set(get_registry().tasks)
    flat_suite = _flat(suite.resolved())
    for task in suite.model.tasks:
        path = folder / f"{task}.yaml"
        assert yaml.safe_load(path.read_text())["base"] == "suite.yaml", path
        recipe = load_recipe(path)
        assert recipe.name == task and recipe.model.tasks == [task]
        own = {k for k, src in recipe.sources().items() if src.startswith(f"{path}:")}
        for key, value in _flat(recipe.resolved()).items():
            if key not in own:
                assert value == flat_suite[key], (path.name, key)


def _flat(data, prefix=""):
    out = {}
    for k, v in data.items():
        if isinstance(v, dict) and v:
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def test_shipped_recipes_are_honest():
    """No shipped recipe uses privileged state: ground truth is a named variant, not a default."""
    for path in RECIPES:
        resolved = load_recipe(path).resolved()
        assert resolved["pose_estimator"]["type"] == "registration", path.name
        assert resolved["policy"].get("labels", "estimated") == "estimated", path.name
        assert resolved["policy"].get("execution", {}).get("planning_scene", "observed") == "observed", path.name
