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
