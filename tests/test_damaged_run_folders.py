"""Run and checkpoint folders damaged in ways a careless hand or a broken disk leaves them,
through the real `foci eval` and `foci report`: each is one line naming the file and what to
do, never a traceback, a blame on another recipe, or a file called missing that is there."""

from __future__ import annotations

import shutil

import pytest

from tests.conftest import foci_here
from tests.test_run_folders import one_line, recipe_file, rows, trained


@pytest.fixture
def evaluated(play, tmp_path):
    """(recipe, run, results folder) after one whole evaluation of 3 episodes."""
    recipe, run, out = recipe_file(tmp_path), trained(tmp_path / "run", play), tmp_path / "e"
    first = foci_here("eval", recipe, "-c", run, "--out", out)
    assert first.returncode == 0, first.stderr
    return recipe, run, out


def test_warm_up_notes_that_are_not_text_are_skipped_like_cut_lines(evaluated):
    recipe, run, out = evaluated
    (out / "warmups.jsonl").write_bytes(b"\xff\xfe\x00\x80 not text\n")
    more = foci_here("eval", recipe, "-c", run, "--out", out, "--episodes", "4")
    assert more.returncode == 0, more.stderr
    assert len(rows(out / "results.jsonl")) == 4
    assert foci_here("report", out).returncode == 0


def test_a_results_folder_whose_recipe_is_damaged_is_not_blamed_on_another_recipe(evaluated):
    recipe, run, out = evaluated
    (out / "recipe.yaml").write_bytes(b"\xff\xfe not text")
    result = foci_here("eval", recipe, "-c", run, "--out", out, "--episodes", "4")
    assert result.returncode == 2
    line = one_line(result)
    assert f"{out / 'recipe.yaml'} is damaged" in line and "--fresh" in line, line
    assert "another recipe: '" not in line
    (out / "recipe.yaml").write_text("- a list\n- not a recipe\n")
    assert "is damaged" in one_line(foci_here("eval", recipe, "-c", run, "--out", out, "--episodes", "4"))
    assert len(rows(out / "results.jsonl")) == 3  # nothing added


def test_a_checkpoint_file_made_a_folder_is_named_as_such(play, tmp_path):
    run = trained(tmp_path / "run", play)
    weights = run / "checkpoints" / "stack-cube" / "weights.json"
    weights.unlink()
    weights.mkdir()
    result = foci_here("eval", recipe_file(tmp_path), "-c", run, "--out", tmp_path / "e")
    assert result.returncode == 2
    assert "weights.json is not a file (the checkpoint was trained with a file there)" in one_line(result)


@pytest.mark.parametrize("lock", ["flock", "file"])
def test_a_lock_file_made_a_folder_is_one_line(play, tmp_path, monkeypatch, lock):
    monkeypatch.setenv("FOCI_RUN_LOCK", lock)
    out = tmp_path / "e"
    (out / ".foci-lock").mkdir(parents=True)
    result = foci_here("eval", recipe_file(tmp_path), "-c", trained(tmp_path / "run", play), "--out", out)
    assert result.returncode == 2
    assert f"{out / '.foci-lock'} is a folder, where the run folder's lock file goes: remove it" in one_line(result)
    shutil.rmtree(out / ".foci-lock")
