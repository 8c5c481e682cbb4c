"""Results are never mixed or lost, through the real `foci` command: a results folder records
which checkpoint (by content) played its rows and refuses another; a checkpoint whose files are
not the ones it was trained with is refused; --fresh discards old results only once the new
checkpoint loads; a run folder has one writer at a time; JSON output holds no NaN; `report`
refuses what `eval` refuses; `report --into` writes only into a results page; an ablation whose
variants would share a folder is refused before any work.

The policy is `tests.toy_play` (real, small: no simulator is started); the other parts are the
installed plugins' defaults, built but not run.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from foci_core.recipes.recipe import build_recipe
from foci_core.running.checkpoints import mark_done, write_record
from tests.conftest import foci_here
from tests.test_cli import FOCI
from tests.test_demofile import _demo

ROOT = Path(__file__).resolve().parents[1]
RECIPE = {
    "name": "play",
    "tasks": ["stack-cube"],
    "policy": {"type": "toy-play"},
    "evaluation": {"episodes": 3, "runs": 1, "plot_episodes": [], "video_episodes": []},
    "executor": {"type": "serial"},
}


def recipe_file(folder: Path, **changes) -> Path:
    path = folder / "play.yaml"
    path.write_text(yaml.safe_dump({**RECIPE, **changes}, sort_keys=False))
    return path


def trained(run: Path, registry, seeds=(0, 1), extra: dict[str, str] | None = None) -> Path:
    """A run folder with a checkpoint of toy-play made as the train stage makes one (record,
    the policy's files, then DONE)."""
    recipe = build_recipe(RECIPE, "<test>", registry=registry)
    folder = run / "checkpoints" / "stack-cube"
    folder.mkdir(parents=True)
    write_record(folder, recipe, ["stack-cube"], run)
    policy = registry.build("policy", "toy-play")
    policy.train([_demo(s) for s in seeds], registry.task("stack-cube").spec, folder)
    for name, text in (extra or {}).items():
        (folder / name).write_text(text)
    mark_done(folder, folder)
    return run


def one_line(result) -> str:
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.stdout + result.stderr
    return lines[0]


def rows(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def strict_json(text: str):
    def refuse(name):
        raise AssertionError(f"{name} is not JSON")

    return json.loads(text, parse_constant=refuse)


# ---------------------------------------------------------------------------- which checkpoint


def test_results_of_another_checkpoint_are_refused_and_a_copy_of_the_same_is_not(play, tmp_path):
    recipe = recipe_file(tmp_path)
    run_a, run_b = trained(tmp_path / "runA", play, (0, 1)), trained(tmp_path / "runB", play, (0, 2))
    out = tmp_path / "e"
    first = foci_here("eval", recipe, "-c", run_a, "--out", out)
    assert first.returncode == 0, first.stderr
    before = (out / "results.jsonl").read_bytes()
    assert len(rows(out / "results.jsonl")) == 3
    other = foci_here("eval", recipe, "-c", run_b, "--out", out, "--episodes", "4")
    assert other.returncode == 2
    line = one_line(other)
    assert "played by another checkpoint" in line and "--fresh" in line, line
    assert (out / "results.jsonl").read_bytes() == before  # nothing added, nothing lost
    # the same checkpoint copied elsewhere is the same one: the evaluation resumes
    shutil.copytree(run_a, tmp_path / "copyA")
    again = foci_here("eval", recipe, "-c", tmp_path / "copyA", "--out", out, "--episodes", "4")
    assert again.returncode == 0, again.stderr
    assert len(rows(out / "results.jsonl")) == 4
    recorded = json.loads((out / "evaluated.json").read_text())["tasks"]["stack-cube"]
    assert recorded["checkpoint"].startswith(str(tmp_path / "copyA"))


@pytest.mark.parametrize(
    "damage, expected",
    [
        (
            lambda f: (f / "weights.json").write_text('{"task": "stack-cube", "learnt": 99}'),
            "weights.json is not the file it was trained with (its content differs",
        ),
        (lambda f: (f / "weights.json").unlink(), "weights.json is missing"),
        # what swapping the GOI and OOI models of a Foci checkpoint is: two files' contents exchanged
        (
            lambda f: [
                (f / "goi.json").rename(f / "tmp"),
                (f / "ooi.json").rename(f / "goi.json"),
                (f / "tmp").rename(f / "ooi.json"),
            ],
            "goi.json is not the file it was trained with (it holds what ooi.json held",
        ),
    ],
)
def test_a_checkpoint_whose_files_changed_is_refused_before_it_loads(play, tmp_path, damage, expected):
    run = trained(tmp_path / "run", play, extra={"goi.json": '{"model": "goi"}', "ooi.json": '{"model": "ooi"}'})
    damage(run / "checkpoints" / "stack-cube")
    result = foci_here("eval", recipe_file(tmp_path), "-c", run, "--out", tmp_path / "e")
    assert result.returncode == 2
    assert expected in one_line(result)
    assert not (tmp_path / "e").exists()


def test_fresh_keeps_the_old_results_when_the_new_checkpoint_does_not_load(play, tmp_path):
    recipe = recipe_file(tmp_path)
    out = tmp_path / "e"
    assert foci_here("eval", recipe, "-c", trained(tmp_path / "runA", play), "--out", out).returncode == 0
    kept = {name: (out / name).read_bytes() for name in ("results.jsonl", "results.json", "report.md", "recipe.yaml")}
    # a policy folder without a record (nothing to verify) whose weights do not load
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "weights.json").write_text('{"learnt": "many"}')
    result = foci_here("eval", recipe, "-c", broken, "--out", out, "--fresh")
    assert result.returncode != 0
    assert {name: (out / name).read_bytes() for name in kept} == kept


def test_fresh_discards_every_output_of_the_evaluation(play, tmp_path):
    from foci_core.running.runfolder import EVALUATION_OUTPUTS, discard_results

    recipe = recipe_file(tmp_path)
    out = tmp_path / "e"
    assert foci_here("eval", recipe, "-c", trained(tmp_path / "runA", play), "--out", out).returncode == 0
    assert {"results.jsonl", "results.json", "report.md", "seeds.json", "evaluated.json"} <= {
        p.name for p in out.iterdir()
    }
    discard_results(out)
    assert not [name for name in EVALUATION_OUTPUTS if (out / name).exists()]
    assert (out / "recipe.yaml").is_file()  # what made the folder stays
    # and `eval --fresh` with another checkpoint starts the folder over, its report included
    result = foci_here(
        "eval", recipe, "-c", trained(tmp_path / "runB", play, (0, 2)), "--out", out, "--fresh", "--episodes", "1"
    )
    assert result.returncode == 0, result.stderr
    assert len(rows(out / "results.jsonl")) == 1
    assert strict_json((out / "results.json").read_text())["tasks"]["stack-cube"]["episodes"] == 1


# ---------------------------------------------------------------------------- reports


def _run_folder_with_rows(tmp_path: Path, lines: list[dict], tasks=("stack-cube",)) -> Path:
    run = tmp_path / "run"
    run.mkdir()
    (run / "recipe.yaml").write_text(yaml.safe_dump({**RECIPE, "tasks": list(tasks)}))
    (run / "results.jsonl").write_text("".join(json.dumps(line) + "\n" for line in lines))
    return run


def _row(episode: int, **changes) -> dict:
    return {
        "run": 0,
        "episode": episode,
        "task": "stack-cube",
        "seed": 10_000 + episode,
        "success": True,
        "failure": None,
        "reason": "",
        "seconds": 1.0,
        **changes,
    }


def test_report_json_and_results_json_hold_no_nan(play, tmp_path):
    other = next(name for name in sorted(play.tasks) if name != "stack-cube")
    run = _run_folder_with_rows(tmp_path, [_row(0), _row(1)], tasks=("stack-cube", other))
    result = foci_here("report", run, "--json")
    assert result.returncode == 0, result.stderr
    summary = strict_json(result.stdout)
    assert summary["tasks"][other]["success_mean"] is None  # no episodes: null, not NaN
    assert summary["tasks"]["stack-cube"]["success_mean"] == 1.0
    strict_json((run / "results.json").read_text())


@pytest.mark.parametrize(
    "line, expected",
    [
        (_row(1, task="pick-cube"), "an episode of task 'pick-cube', which this recipe does not evaluate"),
        (_row(1, seed=777), "was played with seed 777, but the seed list gives it 10001"),
        (_row(7), "holds results of 8 episodes x 1 runs"),
        (_row(1, seconds="slow"), "'seconds' is 'slow', expected a number of seconds"),
        (_row(1, success=False, failure=["grasp"]), "'failure' is ['grasp'], expected a failure category"),
        (_row(1, seconds=float("nan")), "'seconds' is nan, expected a finite number"),
        (_row(1, info=[1]), "'info' is [1], expected a JSON object"),
    ],
)
def test_report_refuses_rows_that_eval_refuses(play, tmp_path, line, expected):
    run = _run_folder_with_rows(tmp_path, [_row(0), line])
    result = foci_here("report", run)
    assert result.returncode == 2
    assert expected in one_line(result)
    assert not (run / "results.json").exists() and not (run / "report.md").exists()


def _ablation(root: Path, record) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    (root / "ablation.json").write_text(json.dumps(record))
    return root


GOOD_ABLATION = {
    "command": "foci ablate x.yaml",
    "tasks": ["stack-cube"],
    "variants": [
        {
            "variant": "base",
            "folder": "base",
            "eval_only": False,
            "changes": [],
            "results": {
                "recipe": "x",
                "tasks": {
                    "stack-cube": {
                        "episodes": 2,
                        "runs": 1,
                        "success_per_run": [0.5],
                        "success_mean": 0.5,
                        "success_std": 0.0,
                        "failures": {"grasp": 1},
                        "training_seconds": 3.0,
                    }
                },
            },
        }
    ],
}


@pytest.mark.parametrize("into", ["ablation.json", "notes.txt", "page.md"])
def test_report_into_writes_only_into_a_results_page(play, tmp_path, into):
    root = _ablation(tmp_path / "abl", GOOD_ABLATION)
    target = root / into
    if into == "page.md":  # a page whose markers were cut apart
        target.write_text("# Results\n\n<!-- foci:section Old -->\nbody\n")
    before = target.read_bytes() if target.exists() else None
    result = foci_here("report", root, "--into", target, "--section", "Main")
    assert result.returncode == 2
    assert str(target) in one_line(result)
    assert (target.read_bytes() if target.exists() else None) == before
    page = tmp_path / "RESULTS.md"
    ok = foci_here("report", root, "--into", page, "--section", "Main")
    assert ok.returncode == 0, ok.stderr
    assert "<!-- foci:section Main -->" in page.read_text() and "50.0 ± 0.0" in page.read_text()


@pytest.mark.parametrize(
    "record, expected",
    [
        ([1, 2], "a JSON list, not an object"),
        ({}, "'tasks' is missing"),
        (
            {
                **GOOD_ABLATION,
                "variants": [
                    {
                        **GOOD_ABLATION["variants"][0],
                        "results": {"tasks": {"stack-cube": {"episodes": 2, "success_mean": "half"}}},
                    }
                ],
            },
            "success_mean is 'half', not a number",
        ),
    ],
)
def test_a_damaged_ablation_record_gets_one_line(play, tmp_path, record, expected):
    root = _ablation(tmp_path / "abl", record)
    result = foci_here("report", root, "--into", tmp_path / "RESULTS.md", "--section", "Main")
    assert result.returncode == 2
    line = one_line(result)
    assert "ablation.json" in line and expected in line, line
    assert not (tmp_path / "RESULTS.md").exists()


def test_ablate_refuses_variants_sharing_a_folder_before_any_work(play, tmp_path):
    recipe = recipe_file(tmp_path)
    out = tmp_path / "abl"
    result = foci_here("ablate", recipe, "--eval-variant", "base!: pose_estimator=gt", "--out", out)
    assert result.returncode == 2
    assert "'base' and 'base!' would both be run in the folder base/" in one_line(result)
    assert not out.exists()


# ---------------------------------------------------------------------------- one writer

HOLD = (
    "import sys, time; from pathlib import Path; from foci_core.running.runfolder import lock_run_folder; "
    "lock_run_folder(Path(sys.argv[1])); print('held', flush=True); time.sleep(120)"
)


def test_a_folder_in_use_is_refused_naming_its_holder_and_a_dead_holders_lock_is_taken_over(play, tmp_path):
    recipe = recipe_file(tmp_path)
    run = trained(tmp_path / "run", play)
    out = tmp_path / "e"
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(out)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        busy = foci_here("eval", recipe, "-c", run, "--out", out)
        assert busy.returncode == 2
        line = one_line(busy)
        assert f"is in use by pid {holder.pid} on {os.uname().nodename}" in line, line
        assert not (out / "results.jsonl").exists()
    finally:
        holder.kill()  # dies holding it: no cleanup runs
        holder.wait()
    assert (out / ".foci-lock").is_file()
    taken = foci_here("eval", recipe, "-c", run, "--out", out)
    assert taken.returncode == 0, taken.stderr
    assert len(rows(out / "results.jsonl")) == 3 and not (out / ".foci-lock").exists()


def _wait_for(condition, seconds: float) -> bool:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.1)
    return False


def test_two_evaluations_into_one_folder_at_once_write_each_episode_once(play, play_env, tmp_path):
    """Both started together, no waiting on anything: exactly one plays the episodes (each seed
    once), the other is refused naming it. Without a lock both play and write every row twice."""
    recipe = recipe_file(tmp_path, policy={"type": "toy-play", "pause": 3.0})
    run = trained(tmp_path / "run", play)
    out = tmp_path / "e"
    command = [FOCI, "eval", str(recipe), "-c", str(run), "--out", str(out)]
    procs = [
        subprocess.Popen(command, env=play_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for _ in range(2)
    ]
    try:
        errors = [p.communicate(timeout=400)[1] for p in procs]
    finally:
        for p in procs:
            p.kill()
    played = rows(out / "results.jsonl")
    assert sorted(r["seed"] for r in played) == sorted({r["seed"] for r in played}), "a seed played twice"
    assert sorted(r["episode"] for r in played) == [0, 1, 2]
    ended = {p.pid: (p.returncode, err) for p, err in zip(procs, errors, strict=True)}
    assert sorted(code for code, _ in ended.values()) == [0, 2], ended
    (winner,) = [pid for pid, (code, _) in ended.items() if code == 0]
    (refused,) = [err for code, err in ended.values() if code == 2]
    assert f"is in use by pid {winner}" in refused, refused


# ---------------------------------------------------------------------------- signals


def _children(pid: int) -> list[int]:
    """The evaluation's worker processes (spawned by multiprocessing; not its resource tracker)."""
    import psutil

    out = []
    try:
        for child in psutil.Process(pid).children(recursive=True):
            try:
                if "spawn_main" in " ".join(child.cmdline()):
                    out.append(child.pid)
            except psutil.Error:
                continue
    except psutil.NoSuchProcess:
        pass
    return out


def _alive(pids: list[int]) -> list[int]:
    import psutil

    alive = []
    for pid in pids:
        try:
            if psutil.Process(pid).status() != psutil.STATUS_ZOMBIE:
                alive.append(pid)
        except psutil.NoSuchProcess:
            continue
    return alive


@pytest.mark.parametrize("signals, code", [((signal.SIGTERM,), 143), ((signal.SIGINT, signal.SIGINT), 130)])
def test_a_signal_stops_eval_and_its_local_workers(play, play_env, tmp_path, signals, code):
    """SIGTERM, or Ctrl-C twice, while both workers play: exit 143/130 with one line, the workers
    gone with it. Without the command's handlers it died by the signal itself (-15, -2) and
    left its workers playing."""
    pytest.importorskip("psutil")
    recipe = recipe_file(tmp_path, policy={"type": "toy-play", "pause": 30.0}, executor={"type": "local", "workers": 2})
    run = trained(tmp_path / "run", play)
    out = tmp_path / "e"
    proc = subprocess.Popen(
        [FOCI, "eval", str(recipe), "-c", str(run), "--out", str(out)],
        env=play_env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        # both workers are up and playing (each takes its first episode's 30 s pause)
        assert _wait_for(lambda: len(_children(proc.pid)) >= 2 and (out / "seeds.json").is_file(), 240)
        time.sleep(3)
        workers = _children(proc.pid)
        for signum in signals:
            proc.send_signal(signum)
            time.sleep(0.3)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == code, err
    assert "Traceback" not in err
    assert len([line for line in err.splitlines() if line.startswith("error:")]) == 1, err
    assert _wait_for(lambda: not _alive(workers), 15), f"workers left running: {_alive(workers)}"
    results = out / "results.jsonl"
    assert not results.exists() or results.read_bytes().endswith(b"\n")  # nothing half-written


def test_a_ctrl_c_swallowed_after_a_demo_is_saved_stops_the_collection(play_env, tmp_path):
    """`foci demos collect` with a simulator whose scene, freed after each demo, gets the Ctrl-C
    while its destructor runs (as SAPIEN's Scene.__del__ does): Python drops that
    KeyboardInterrupt, and the collection must stop anyway, with 130, the demo kept, no
    traceback; run again, it resumes and records each seed once. Without the check it ran on
    to the end and exited 0."""
    out = tmp_path / "demos.h5"
    command = [FOCI, "demos", "collect", "--task", "stack-cube", "--simulator", "toy-recorder"]
    command += ["-n", "4", "--keep-failures", "--out", str(out)]
    first = subprocess.run(command, env=play_env, capture_output=True, text=True, timeout=300)
    assert first.returncode == 130, first.stdout + first.stderr
    assert not out.exists()  # not finished
    partial = sorted(p.name for p in (tmp_path / "demos.h5.partial").glob("seed-*.h5"))
    assert partial == ["seed-0000000000.h5", "seed-0000000001.h5"]  # the interrupted seed's demo is whole
    assert "Traceback" not in first.stderr and "Exception ignored" not in first.stderr, first.stderr
    assert first.stderr.strip().splitlines()[-1].startswith("error: interrupted"), first.stderr
    again = subprocess.run(command, env=play_env, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    from foci_core.data.demofile import read_demos

    assert [d.seed for d in read_demos(out)] == [0, 1, 2, 3]


# ---------------------------------------------------------------------------- training's end


def test_a_checkpoint_with_a_nan_metric_is_not_marked_done(play, tmp_path):
    from foci_core.errors import FociError

    recipe = build_recipe(RECIPE, "<test>", registry=play)
    folder = tmp_path / "run" / "checkpoints" / "stack-cube"
    folder.mkdir(parents=True)
    write_record(folder, recipe, ["stack-cube"], tmp_path / "run")
    (folder / "models").mkdir()
    (folder / "models" / "metrics.json").write_text('{"final_loss": NaN, "steps": 600}')  # as json.dumps writes it
    with pytest.raises(FociError, match=r"models/metrics.json: final_loss = nan; it is not marked done") as info:
        mark_done(folder, folder)
    assert "\n" not in str(info.value)
    assert not (folder / "DONE").exists()


def test_a_training_made_again_starts_from_an_empty_folder_but_keeps_evaluations(play, tmp_path):
    from foci_core.running.checkpoints import clear_for_training

    run = trained(tmp_path / "run", play)
    folder = run / "checkpoints" / "stack-cube"
    (folder / "last.pt").write_bytes(b"a snapshot of the old training")
    (folder / "eval").mkdir()
    (folder / "eval" / "recipe.yaml").write_text("name: x\n")  # `foci eval -c <this folder>`'s default --out
    assert not clear_for_training(tmp_path / "nothing-here", {"stack-cube": "abc"})
    assert clear_for_training(folder, {"stack-cube": "abc"})  # finished (DONE): made again from scratch
    assert sorted(p.name for p in folder.iterdir()) == ["eval"]
    # an interrupted training of the same demos is resumed, one of other demos is not
    recipe = build_recipe(RECIPE, "<test>", registry=play)
    write_record(folder, recipe, ["stack-cube"], run, made_from={"stack-cube": "abc"})
    (folder / "last.pt").write_bytes(b"half a training")
    assert not clear_for_training(folder, {"stack-cube": "abc"})
    assert (folder / "last.pt").is_file()
    assert clear_for_training(folder, {"stack-cube": "other"})
    assert not (folder / "last.pt").exists()


@pytest.mark.parametrize("weights", ['{"learnt": 3', b"\xff\xfe not text"])
def test_a_policy_file_that_is_not_json_is_the_inputs_fault(play, tmp_path, weights):
    folder = tmp_path / "policy"  # a policy's own folder: no record to verify it by
    folder.mkdir()
    (folder / "weights.json").write_bytes(weights if isinstance(weights, bytes) else weights.encode())
    result = foci_here("eval", recipe_file(tmp_path), "-c", folder, "--out", tmp_path / "e")
    assert result.returncode == 2
    line = one_line(result)
    assert "policy 'toy-play'" in line and "could not read a file it was given" in line, line
    assert "a fault of the input, not of the plugin" in line


def test_results_are_not_written_over_the_checkpoint_itself(play, tmp_path):
    run = trained(tmp_path / "run", play)
    folder = run / "checkpoints" / "stack-cube"
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    result = foci_here("eval", recipe_file(tmp_path), "-c", folder, "--out", folder)
    assert result.returncode == 2
    assert "is the checkpoint of 'stack-cube' itself" in one_line(result)
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before
