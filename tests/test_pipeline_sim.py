"""The whole pipeline on the real simulator: `foci run` end to end, the Foci policy's execution
chain on a demo's own segments, and a parallel eval that is killed, resumes on Ray, and gives
what a serial eval gives. Whole commands run in this process (`foci_here`), sharing its warm
renderer, except those that must be processes of their own (killed, or workers)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from foci_core.running.episode_rows import comparable_episodes
from tests.conftest import foci_here
from tests.test_cli import FOCI

pytestmark = [pytest.mark.sim, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]

SMALL = {
    "name": "tiny",
    "tasks": ["stack-cube"],
    "demos": {"count": 1, "seed": 0},
    "evaluation": {"episodes": 2, "runs": 1, "seed": 10000, "plot_episodes": [0], "video_episodes": [1]},
    "simulator": {"type": "maniskill"},
    "segmenter": {"type": "pelt"},
    "pose_estimator": {"type": "gt"},
    "pointcloud_encoder": {"type": "pointnet2"},
    "text_encoder": {"type": "hash"},
    "goal_head": {"type": "gmm", "components": 2, "hidden": 64},
    "planner": {"type": "fcl-rrt"},
    "embodiment": {"type": "panda"},
    "policy": {
        "type": "foci",
        "width": 32,
        "heads": 2,
        "num_points": 128,
        "samples": 2,
        "training": {"steps": 30, "batch_size": 4, "checkpoint_every": 10, "threads": 1},
    },
}


def _write(tmp_path: Path, data: dict, name: str = "tiny.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("run")
    recipe = _write(tmp, SMALL)
    out = tmp / "out"
    proc = foci_here("run", recipe, "--out", out, "--json")
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return recipe, out, proc


def test_foci_run_end_to_end(tiny_run):
    recipe, out, proc = tiny_run
    for name in (
        "recipe.yaml",
        "versions.json",
        "demos/stack-cube.h5",
        "segments/stack-cube.json",
        "checkpoints/stack-cube/DONE",
        "results.jsonl",
        "results.json",
        "report.md",
        "episodes/stack-cube-run0-episode0.png",
        "episodes/stack-cube-run0-episode1.mp4",
        "episodes/stack-cube-run0-episode1.gif",
    ):
        assert (out / name).exists(), name
    import imageio.v2 as imageio

    frames = [f for f in imageio.get_reader(out / "episodes/stack-cube-run0-episode1.mp4")]
    assert frames and frames[0].shape == (240, 320, 3)  # (how many: as long as the episode moved)
    assert frames[0].std() > 10  # a picture of the scene, not a blank
    assert "(episodes/stack-cube-run0-episode1.mp4)" in (out / "report.md").read_text()
    rows = [
        json.loads(text_line) for text_line in (out / "results.jsonl").read_text().splitlines() if text_line.strip()
    ]
    assert [(r["run"], r["episode"]) for r in rows] == [(0, 0), (0, 1)]
    assert all(r["seed"] >= 10000 for r in rows)
    assert all(r["success"] or r["failure"] in ("pose_estimate", "planning", "grasp", "execution") for r in rows)
    summary = json.loads((out / "results.json").read_text())
    assert summary["tasks"]["stack-cube"]["episodes"] == 2
    seen = json.loads((out / "checkpoints/stack-cube/policy.json").read_text())["seen_rotations"]["stack-cube"]
    assert set(seen) == {"cube_a", "cube_b"}  # where the demo found each object: what breaks a tie
    rotation = np.asarray(seen["cube_a"][0])
    assert np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6)
    versions = json.loads((out / "versions.json").read_text())
    assert versions["plugins"]["policy"]["distribution"] == "foci"
    assert json.loads(proc.stdout)["results"]["tasks"]["stack-cube"]["episodes"] == 2
    # stages whose outputs exist are reused: a second run trains nothing and adds no episode
    again = foci_here("run", recipe, "--out", out)
    assert again.returncode == 0, again.stderr[-2000:]
    assert "reusing" in again.stdout
    assert len((out / "results.jsonl").read_text().splitlines()) == 2


class DemoSegmentPredictor:
    """Stands in for the trained model: returns the demo's own relative segment (an oracle).

    The test is of the execution chain (poses -> T_tcp -> planning -> tracking), not of the model.
    """

    def __init__(self, segments):
        self.segments = segments

    def predict(self, source_cloud, target_cloud, instruction, samples=1, source_in_target=None, seed=0):
        from foci_core.geometry.se3 import Pose

        rel = self.segments[instruction]
        return Pose(np.repeat(rel.matrix[None], samples, axis=0))


@pytest.mark.parametrize("task_name", ["stack-cube"])
def test_gt_policy_executes_the_demo_segments_on_the_demo_seed(task_name, tmp_path):
    from foci_core.geometry.relative_motion import relative_waypoints
    from foci_core.plugins.registry import get_registry
    from foci_core.recipes.recipe import build_recipe
    from foci_core.running.built_parts import Parts

    recipe = build_recipe(dict(SMALL, tasks=[task_name]), "<test>")
    parts = Parts(recipe)
    try:
        task = get_registry().task(task_name).spec
        demo = parts.true_simulator().expert_demo(task, 3)
        assert demo.success
        policy = parts.policy
        segments = parts.segmenter.segment(demo, task)
        oracle = DemoSegmentPredictor({s.instruction: relative_waypoints(demo, s, 3) for s in segments})
        policy.predictors = {"GOI": oracle, "OOI": oracle}
        truth = parts.true_simulator()  # films the episode; the policy sees it through the guard
        truth.record_video(True)  # filmed as evaluation.video_episodes films it
        result = policy.run_episode(parts.simulator, task, 3)
        assert result.success, result.to_dict()
        frames, fps = truth.video()
        every = truth.config.video.every
        steps = truth.current_demo(task, 3).length
        assert len(frames) == -(-steps // every) and fps == truth.env.control_freq / every
        assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 1  # the robot moved
        truth.record_video(False)
        truth.reset(task, 3)
        assert truth.video() == ([], 0.0)
    finally:
        parts.close()


def test_killed_parallel_eval_resumes_on_ray_and_matches_serial_episode_by_episode(tiny_run, tmp_path):
    """A local process pool killed halfway, resumed on a local Ray instance with 2 CPUs: nothing
    lost or repeated, and run 0 bit-identical, episode by episode (predicted waypoints, pose
    errors, outcome), to the serial evaluation of `foci run`, which played those seeds after
    collecting demos and training in the same process."""
    pytest.importorskip("ray")
    recipe, out, _ = tiny_run
    eval_dir = tmp_path / "eval"
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}  # a Ray instance of its own
    args = [
        FOCI,
        "eval",
        str(recipe),
        "--checkpoint",
        str(out),
        "--episodes",
        "2",
        "--runs",
        "2",
        "--out",
        str(eval_dir),
        "--set",
        "executor.workers=2",
    ]
    proc = subprocess.Popen(
        [*args, "--executor", "local"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
        env=env,
    )
    results = eval_dir / "results.jsonl"
    deadline = time.time() + 900
    while time.time() < deadline and proc.poll() is None:
        if results.exists() and results.read_text().count("\n") >= 1:
            break
        time.sleep(0.2)
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    first = [json.loads(text_line) for text_line in results.read_text().splitlines() if text_line.strip()]
    assert 1 <= len(first) < 4, "the pool was to be killed halfway"
    done = subprocess.run([*args, "--executor", "ray"], capture_output=True, text=True, timeout=900, env=env)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "on ray (2 actors" in done.stdout
    rows = [json.loads(text_line) for text_line in results.read_text().splitlines() if text_line.strip()]
    assert sorted((r["run"], r["episode"]) for r in rows) == [(0, 0), (0, 1), (1, 0), (1, 1)]
    assert rows[: len(first)] == first  # what was written before the kill is kept as it was
    serial = comparable_episodes(out / "results.jsonl")
    assert sorted(serial) == [("stack-cube", 0, 0), ("stack-cube", 0, 1)]
    assert {k: v for k, v in comparable_episodes(results).items() if k[1] == 0} == serial
    assert {r["seed"] for r in rows} == {10000, 10001, 110000, 110001}  # runs never share a seed
    assert (eval_dir / "episodes" / "stack-cube-run1-episode0.png").is_file()  # plotted by a worker
    warmups = [json.loads(text_line) for text_line in (eval_dir / "warmups.jsonl").read_text().splitlines()]
    assert {w["executor"] for w in warmups} <= {"local", "ray"} and all(w["seconds"] > 0 for w in warmups)
    assert sum(w["executor"] == "ray" for w in warmups) == min(2, 4 - len(first))  # once per Ray actor used


def test_ablate_shares_demos_and_prints_one_table(tiny_run, tmp_path):
    """Every policy runs through the guard: an honest setting reads true state only to score or
    to label failures; an evaluation-only variant reuses the base's checkpoint."""
    import shutil

    recipe, out, _ = tiny_run
    from foci_core.recipes.recipe import load_recipe
    from foci_core.running.ablation import demos_folder

    root = tmp_path / "ablate"
    shared = root / demos_folder(load_recipe(recipe))  # the variants' demos: the same simulator and demos
    shared.mkdir(parents=True)
    shutil.copy(out / "demos" / "stack-cube.h5", shared / "stack-cube.h5")
    proc = foci_here(
        "ablate",
        recipe,
        "--segmenter",
        "fixed10",
        "--head",
        "one-stage",
        "--policy",
        "goal-only",
        "--policy",
        "replay",
        "--variant",
        "kbc: policy.type=keyframe-bc; policy.steps=60; policy.validate_every=20",
        "--eval-variant",
        "noisy: pose_estimator.type=noisy-mild",
        "--set",
        "evaluation.episodes=1",
        "--set",
        "evaluation.plot_episodes=[]",
        "--set",
        "evaluation.video_episodes=[]",
        "--set",
        "pose_estimator.type=registration",
        "--out",
        root,
        "--json",
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    data = json.loads(proc.stdout)
    labels = [v["variant"] for v in data["variants"]]
    assert labels == [
        "base",
        "segmenter=fixed10",
        "goal_head=one-stage",
        "policy=goal-only",
        "policy=replay",
        "kbc",
        "noisy",
    ]
    for v in data["variants"]:
        assert v["results"]["tasks"]["stack-cube"]["episodes"] == 1
    honest = {"scoring", "failure-label"}
    for label in ("base", "policy-goal-only", "policy-replay", "kbc", "noisy"):
        rows = [
            json.loads(text_line)
            for text_line in (root / label / "results.jsonl").read_text().splitlines()
            if text_line.strip()
        ]
        # the paper's pose-noise study perturbs true poses: a named privileged variant
        allowed = honest | {"gt-pose"} if label == "noisy" else honest
        assert rows and all(set(r["privileged_reads"]) <= allowed for r in rows), label
        assert all(r["privileged_reads"].get("scoring", 0) >= 1 for r in rows)  # success is read to score
    assert (root / "segmenter-fixed10" / "recipe.yaml").exists()
    resolved = yaml.safe_load((root / "segmenter-fixed10" / "recipe.yaml").read_text())
    assert resolved["segmenter"] == {"type": "fixed10", "frames": 10}
    assert resolved["policy"]["width"] == 32  # the recipe's policy settings are kept by a swap
    kbc = yaml.safe_load((root / "kbc" / "recipe.yaml").read_text())["policy"]
    assert kbc["type"] == "keyframe-bc" and kbc["steps"] == 60 and kbc["width"] == 32
    assert not (root / "segmenter-fixed10" / "demos").exists()  # the shared demos were used
    assert not (root / "noisy" / "checkpoints").exists()  # evaluation only: the base's checkpoint
    table = (root / "ablation.md").read_text()
    assert "| noisy |" in table and "reused" in table and (root / "ablation.png").is_file()


def test_a_real_checkpoint_is_refused_for_another_task_or_other_model_settings(tiny_run, tmp_path):
    recipe, out, _ = tiny_run
    checkpoint = out / "checkpoints" / "stack-cube"
    record = json.loads((checkpoint / "checkpoint.json").read_text())
    assert record["tasks"] == ["stack-cube"] and record["model"]["policy"]["width"] == SMALL["policy"]["width"]
    assert (checkpoint / "DONE").read_text().splitlines()[0] == "."
    for extra, expected in (
        (
            ["--set", "tasks=[peg-insertion]"],
            "trained on task 'stack-cube'; the recipe evaluates it on 'peg-insertion'",
        ),
        (["--set", "policy.width=64"], "trained with policy.width=32, the recipe says 64"),
    ):
        proc = subprocess.run(
            [FOCI, "eval", str(recipe), "--checkpoint", str(checkpoint), "--out", str(tmp_path / "eval"), *extra],
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert proc.returncode == 2, proc.stderr[-2000:]
        assert proc.stderr.count("\n") == 1 and expected in proc.stderr
        assert not (tmp_path / "eval").exists()


def test_a_moved_run_folder_still_evaluates(tiny_run, tmp_path, monkeypatch):
    import shutil

    recipe, out, _ = tiny_run
    moved = tmp_path / "moved" / "run"
    shutil.copytree(out, moved, ignore=shutil.ignore_patterns("eval"))
    monkeypatch.chdir(tmp_path)
    proc = foci_here(
        "eval",
        recipe,
        "--checkpoint",
        moved,
        "--episodes",
        "1",
        "--set",
        "evaluation.plot_episodes=[]",
        "--set",
        "evaluation.video_episodes=[]",
        "--out",
        tmp_path / "eval",
        "--json",
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert json.loads(proc.stdout)["tasks"]["stack-cube"]["episodes"] == 1
