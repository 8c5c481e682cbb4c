"""Seed lists and results.jsonl: a resumed evaluation extends the same seeds or refuses, runs
never share a seed, and a results line of the wrong shape is named by its line number."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

from foci_core.errors import DataFileError, RecipeError
from foci_core.recipes.sections import RUN_SEED_STRIDE
from foci_core.running.episode_rows import SeedList, episode_seed, plan_episodes, read_rows, seed_lists
from tests.test_cli import FOCI

ROOT = Path(__file__).resolve().parents[1]


def _rows(path: Path, first_seed: int, episodes: int, runs: int, task: str = "stack-cube") -> list:
    with path.open("a") as f:
        for run, seeds in enumerate(seed_lists(first_seed, episodes, runs)):
            for index, seed in enumerate(seeds):
                f.write(
                    json.dumps(
                        {
                            "run": run,
                            "episode": index,
                            "task": task,
                            "seed": seed,
                            "success": True,
                            "failure": None,
                            "seconds": 1.0,
                        }
                    )
                    + "\n"
                )
    return read_rows(path)


def test_seed_lists_extend_and_never_repeat_across_runs():
    small, large = seed_lists(10_000, 3, 2), seed_lists(10_000, 6, 4)
    for run, seeds in enumerate(small):
        assert large[run][:3] == seeds  # more episodes or runs extend the same list
    flat = [s for seeds in large for s in seeds]
    assert len(set(flat)) == len(flat)
    # the issue's case: 6 x 1 then 3 x 2 into one folder; run 1 must not replay run 0's scenes
    assert not set(seed_lists(10_000, 6, 1)[0]) & set(seed_lists(10_000, 3, 2)[1])
    assert episode_seed(10_000, 1, 0) == 10_000 + RUN_SEED_STRIDE


def test_resume_with_fewer_episodes_than_done_refuses(tmp_path):
    rows = _rows(tmp_path / "results.jsonl", 10_000, 6, 1)
    with pytest.raises(RecipeError, match=r"6 episodes x 1 runs; 3 x 2 would leave 3 of them out.*--episodes 6"):
        plan_episodes(tmp_path, ["stack-cube"], SeedList(10_000, 3, 2), rows, print)
    assert not (tmp_path / "seeds.json").exists()


def test_resume_with_more_episodes_and_runs_extends_and_says_so(tmp_path):
    rows = _rows(tmp_path / "results.jsonl", 10_000, 3, 1)
    said: list[str] = []
    plan_episodes(tmp_path, ["stack-cube"], SeedList(10_000, 3, 1), rows, said.append)
    assert said == []  # same list: nothing to say
    plan = plan_episodes(tmp_path, ["stack-cube"], SeedList(10_000, 6, 2), rows, said.append)
    assert len(said) == 1 and "extending the seed list" in said[0] and "3 episodes x 1 runs -> 6 x 2" in said[0]
    assert [e.seed for e in plan if e.run == 0][:3] == [r["seed"] for _, r in rows]
    assert {e.seed for e in plan if e.run == 1} == set(seed_lists(10_000, 6, 2)[1])
    recorded = json.loads((tmp_path / "seeds.json").read_text())
    assert (recorded["episodes"], recorded["runs"]) == (6, 2) and recorded["seeds"] == seed_lists(10_000, 6, 2)


def test_results_of_the_old_overlapping_seeds_are_refused_by_line(tmp_path):
    path = tmp_path / "results.jsonl"
    _rows(path, 10_000, 2, 1)
    with path.open("a") as f:  # run 1 as Foci wrote it before: seeds continuing run 0's
        f.write(json.dumps({"run": 1, "episode": 0, "task": "stack-cube", "seed": 10_002, "success": False}) + "\n")
    with pytest.raises(RecipeError, match=r"results.jsonl:3: run 1 episode 0 was played with seed 10002.*--fresh"):
        plan_episodes(tmp_path, ["stack-cube"], SeedList(10_000, 2, 2), read_rows(path), print)


@pytest.mark.parametrize(
    "line, problem",
    [
        ('{"run": 0, "episode": 1, "task": "stack-cube", "seed": 10001}', "no 'success'"),
        ('{"run": "0", "episode": 1, "task": "stack-cube", "seed": 10001, "success": true}', "'run' is '0'"),
        ('{"run": true, "episode": 1, "task": "stack-cube", "seed": 10001, "success": true}', "'run' is True"),
        ("[1, 2]", "expected a JSON object, got list"),
        ('{"run": 0, "episode": 1, "task"', "not JSON"),
        ('{"run": 0, "episode": 0, "task": "stack-cube", "seed": 10000, "success": true}', "already on line 1"),
    ],
)
def test_a_results_line_of_the_wrong_shape_is_named_by_its_number(tmp_path, line, problem):
    path = tmp_path / "results.jsonl"
    _rows(path, 10_000, 1, 1)
    path.write_text(path.read_text() + line + "\n")
    with pytest.raises(DataFileError, match=rf"results.jsonl:2: .*{problem}"):
        read_rows(path)


def test_a_last_line_cut_short_by_a_kill_is_left_out(tmp_path):
    path = tmp_path / "results.jsonl"
    _rows(path, 10_000, 2, 1)
    path.write_text(path.read_text() + '{"run": 0, "episode": 2, "ta')
    assert [r["episode"] for _, r in read_rows(path)] == [0, 1]


def _run_folder(tmp_path: Path) -> Path:
    run = tmp_path / "run"
    run.mkdir()
    shutil.copy(ROOT / "recipes" / "quickstart.yaml", run / "recipe.yaml")
    return run


def test_report_names_a_bad_results_line_in_one_line(tmp_path):
    run = _run_folder(tmp_path)
    _rows(run / "results.jsonl", 10_000, 2, 1)
    with (run / "results.jsonl").open("a") as f:
        f.write('{"run": 0, "episode": 5, "task": "stack-cube", "seed": 10005}\n')
    proc = subprocess.run([FOCI, "report", str(run)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = [text_line for text_line in (proc.stdout + proc.stderr).splitlines() if text_line.strip()]
    assert len(lines) == 1 and "results.jsonl:3: no 'success'" in lines[0], lines
    assert "Traceback" not in proc.stderr
    assert not (run / "results.json").exists()


def test_a_failed_eval_that_wrote_no_results_does_not_block_the_next(tmp_path):
    from foci_core.recipes.recipe import load_recipe
    from foci_core.running.runfolder import prepare_run_dir

    out = tmp_path / "eval"
    prepare_run_dir(load_recipe(ROOT / "recipes" / "quickstart.yaml"), out)
    (out / "results.jsonl").write_text("")  # what an older Foci left when the eval failed at once
    other = load_recipe(ROOT / "recipes" / "quickstart.yaml", ["pose_estimator=gt"])
    prepare_run_dir(other, out)  # no "holds results of another recipe"
    (out / "results.jsonl").write_text('{"run": 0}\n')
    with pytest.raises(RecipeError, match="holds results of another recipe"):
        prepare_run_dir(load_recipe(ROOT / "recipes" / "quickstart.yaml"), out)


def test_the_executor_may_change_between_resumes(tmp_path):
    from foci_core.recipes.recipe import load_recipe
    from foci_core.running.runfolder import prepare_run_dir

    out = tmp_path / "eval"
    prepare_run_dir(load_recipe(ROOT / "recipes" / "quickstart.yaml"), out)
    (out / "results.jsonl").write_text('{"run": 0}\n')
    recipe = load_recipe(ROOT / "recipes" / "quickstart.yaml", ["executor=ray", "executor.workers=8"])
    assert recipe.model.executor.type == "ray" and recipe.model.executor.workers == 8
    prepare_run_dir(recipe, out)


def test_unknown_executor_is_one_line(tmp_path):
    proc = subprocess.run(
        [FOCI, "eval", str(ROOT / "recipes" / "quickstart.yaml"), "-c", str(tmp_path), "--executor", "dask"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 2
    lines = [text_line for text_line in (proc.stdout + proc.stderr).splitlines() if text_line.strip()]
    assert len(lines) == 1 and "--executor 'dask'" in lines[0] and "serial, local, ray" in lines[0], lines


def test_comparable_episodes_leave_out_only_the_timings(tmp_path):
    from foci_core.running.episode_rows import comparable_episodes

    def row(seconds, plan, success):
        return (
            json.dumps(
                {
                    "run": 0,
                    "episode": 0,
                    "task": "stack-cube",
                    "seed": 10000,
                    "success": success,
                    "failure": None,
                    "reason": "",
                    "seconds": seconds,
                    "info": {"plan_seconds": plan, "obstacles": 1},
                }
            )
            + "\n"
        )

    a, b, c = tmp_path / "a.jsonl", tmp_path / "b.jsonl", tmp_path / "c.jsonl"
    a.write_text(row(1.0, 0.1, True))
    b.write_text(row(2.5, 0.7, True))
    c.write_text(row(1.0, 0.1, False))
    assert comparable_episodes(a) == comparable_episodes(b)
    assert comparable_episodes(a) != comparable_episodes(c)
    assert comparable_episodes(a)[("stack-cube", 0, 0)]["info"] == {"obstacles": 1}
