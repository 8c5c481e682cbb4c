"""Each task says how hard its objects are to ground (`TaskSpec.grounding_difficulty`), and
`foci tasks --json` gives it (no simulator)."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from foci_cli.app import app
from foci_core.errors import PluginError


def test_foci_tasks_json_gives_each_task_its_grounding_difficulty():
    data = json.loads(CliRunner().invoke(app, ["tasks", "--json"]).stdout)
    grounding = {t["name"]: t["grounding_difficulty"] for t in data["tasks"]}
    assert set(grounding.values()) <= {"easy", "hard"}
    assert grounding["stack-cube"] == "easy" and grounding["open-drawer"] == "easy"
    assert grounding["peg-insertion"] == grounding["plug-charger"] == grounding["poke-cube"] == "hard"


def test_a_task_with_an_unknown_grounding_difficulty_is_refused_in_one_line():
    from foci_maniskill import maniskill_task
    from foci_maniskill.taskdef import grasp_subtask

    with pytest.raises(PluginError, match=r"task 'x': grounding_difficulty 'medium'; accepted: easy, hard"):
        maniskill_task(
            "x",
            "PickCube-v1",
            "x",
            [grasp_subtask("cube", "cube")],
            objects={"cube": "cube"},
            expert="m:f",
            grounding_difficulty="medium",
        )
