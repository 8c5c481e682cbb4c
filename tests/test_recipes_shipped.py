"""Every recipe shipped in recipes/ validates against the installed plugins."""

from pathlib import Path

import pytest

from foci_core.recipes.recipe import load_recipe

RECIPES = sorted((Path(__file__).resolve().parents[1] / "recipes").glob("*.yaml"))


def test_there_is_a_quickstart_and_a_recipe_per_task():
    from foci_core.plugins.registry import get_registry

    names = {p.stem for p in RECIPES}
    assert "quickstart" in names
    assert set(get_registry().tasks) <= names


@pytest.mark.parametrize("path", RECIPES, ids=lambda p: p.stem)
def test_recipe_validates(path):
    recipe = load_recipe(path)
    assert recipe.model.tasks
    assert (
        recipe.model.evaluation.seed
        >= recipe.model.demos.seed + recipe.model.demos.count * recipe.model.demos.max_attempts
    )


def test_each_task_recipe_is_the_suite_with_its_own_task():
    """The per-task recipes share the suite's settings: each is `base: suite.yaml`, and every value
    it does not write itself is the suite's."""
    import yaml

    from foci_core.plugins.registry import get_registry

    folder = RECIPES[0].parent
    suite = load_recipe(folder / "suite.yaml")
    everything = load_recipe(folder / "suite-all.yaml").model.tasks
    assert set(everything) == set(get_registry().tasks) and len(everything) == len(set(everything))
    flat_suite = _flat(suite.resolved())
    for task in everything:
        path = folder / f"{task}.yaml"
        assert yaml.safe_load(path.read_text())["base"] == "suite.yaml", path
        recipe = load_recipe(path)
        assert recipe.name == task and recipe.model.tasks == [task]
        own = {k for k, src in recipe.sources().items() if src.startswith(f"{path}:")}
        for key, value in _flat(recipe.resolved()).items():
            if key not in own:
                assert value == flat_suite[key], (path.name, key)


def test_the_suites_split_the_tasks_and_all_holds_both():
    """suite.yaml keeps the nine tasks of the main table, suite-path.yaml the ones whose success
    depends on the path, suite-all.yaml both, in that order; each has the suite's settings, but
    that the waypoints of the suites holding the path tasks follow their segments
    (`policy.horizon: auto`: a full turn is not three points)."""
    folder = RECIPES[0].parent
    main, path, everything = (load_recipe(folder / f"{n}.yaml") for n in ("suite", "suite-path", "suite-all"))
    assert len(main.model.tasks) == 9 and "crank-turn" in path.model.tasks and "drawer-put" in path.model.tasks
    assert not set(main.model.tasks) & set(path.model.tasks)
    assert everything.model.tasks == main.model.tasks + path.model.tasks
    horizon = {"policy.horizon", "policy.waypoint_spacing", "policy.waypoint_turn_deg", "policy.max_horizon"}
    flat = _flat(main.resolved())
    for recipe, own in ((path, horizon), (everything, horizon)):
        skip = {"name", "tasks"} | own
        assert {k: v for k, v in _flat(recipe.resolved()).items() if k not in skip} == {
            k: v for k, v in flat.items() if k not in skip
        }
    assert _flat(path.resolved())["policy.horizon"] == _flat(everything.resolved())["policy.horizon"] == "auto"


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
        assert resolved["grounding"]["type"] == "model-search", path.name  # no render ids
        assert resolved["policy"].get("labels", "estimated") == "estimated", path.name
        assert resolved["policy"].get("execution", {}).get("planning_scene", "observed") == "observed", path.name
