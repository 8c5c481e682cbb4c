"""A third-party plugin package appears after `pip install`, with no change to Foci: its segmenter
is listed and selected, and its task (ManiSkill's PushCube-v1, with its own expert) runs through
`foci run` end to end."""

import importlib
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from foci_core.geometry.se3 import Pose
from foci_core.types import Demo
from tests.plugin_site import install_into
from tests.test_cli import run_foci
from tests.toy_plugins import TOY_TASK

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "foci-plugin-example"


@pytest.fixture(scope="module")
def installed_example(tmp_path_factory):
    target = tmp_path_factory.mktemp("site")
    install_into(EXAMPLE, target)
    return target


def test_example_plugin_is_listed_and_selected(installed_example, tmp_path):
    import os

    env = dict(os.environ, PYTHONPATH=str(installed_example))
    before = json.loads(run_foci("plugins", "--json", check=True).stdout)
    assert "last-fraction" not in {p["name"] for p in before["plugins"]}

    data = json.loads(run_foci("plugins", "--kind", "segmenter", "--json", env=env, check=True).stdout)
    entry = next(p for p in data["plugins"] if p["name"] == "last-fraction")
    assert entry["distribution"] == "foci-plugin-example" and entry["version"] == "0.1.0"
    assert entry["aliases"] == {"last-half": {"fraction": 0.5}}

    recipe = tmp_path / "uses-example.yaml"
    recipe.write_text("name: example\nsegmenter: last-half\n")
    proc = run_foci("recipe", "validate", str(recipe), "--json", env=env)
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["recipe"]["segmenter"] == {"type": "last-half", "fraction": 0.5}
    assert data["plugins"]["segmenter"]["distribution"] == "foci-plugin-example"


def test_example_segmenter_segments_a_demo(installed_example, monkeypatch):
    monkeypatch.syspath_prepend(str(installed_example))
    importlib.invalidate_caches()
    monkeypatch.setenv("FOCI_PLUGINS", "example")
    from foci_core.plugins.registry import load_registry

    registry = load_registry()
    segmenter = registry.build("segmenter", "last-half")
    steps = 40
    demo = Demo(
        task="toy-stack",
        seed=0,
        tcp_poses=Pose.identity((steps,)),
        gripper_closed=np.zeros(steps, bool),
        qpos=np.zeros((steps, 7)),
        object_poses={},
        subtask_ends=[20, 39],
        observations={},
        success=True,
    )
    segments = segmenter.segment(demo, TOY_TASK)
    assert [(s.t_start, s.t_goal) for s in segments] == [(10, 20), (30, 39)]


def test_example_task_is_listed_with_its_distribution(installed_example):
    import os

    env = dict(os.environ, PYTHONPATH=str(installed_example))
    tasks = json.loads(run_foci("tasks", "--json", env=env, check=True).stdout)["tasks"]
    push = next(t for t in tasks if t["name"] == "push-cube")
    assert push["distribution"] == "foci-plugin-example" and push["simulator"] == "maniskill"
    assert push["env_id"] == "PushCube-v1" and [s["kind"] for s in push["subtasks"]] == ["GOI"]


@pytest.mark.sim
@pytest.mark.slow
def test_the_example_task_works_as_shipped(installed_example, tmp_path, monkeypatch):
    """The task comes only from the example package (ManiSkill env, object map, expert): from one
    demo, a small model trained for seconds pushes the cube into the goal on at least 8 of 10
    unseen seeds, with the honest settings of the shipped recipes (registration poses, labels
    from them, obstacles read off the camera; in this process, with the package on the path
    and the registry loaded again, as a fresh `foci` would)."""
    import foci_core.plugins.registry as registry_module
    from tests.conftest import foci_here

    monkeypatch.syspath_prepend(str(installed_example))
    importlib.invalidate_caches()
    monkeypatch.setattr(registry_module, "_CACHED", registry_module.load_registry())
    shipped = yaml.safe_load((EXAMPLE / "push-cube.yaml").read_text())
    assert shipped["tasks"] == ["push-cube"] and shipped["base"] == "../../recipes/suite.yaml"
    recipe = tmp_path / "push.yaml"
    # the suite's settings (as the example's push-cube.yaml), the model made small: the hash
    # text encoder, a 2-component head, 32 wide, 256 points, 150 training steps
    recipe.write_text(
        yaml.safe_dump(
            {
                "base": str(ROOT / "recipes" / "suite.yaml"),
                "name": "push",
                "tasks": ["push-cube"],
                "evaluation": {"episodes": 10, "runs": 1, "seed": 10000},
                "text_encoder": {"type": "hash"},
                "goal_head": {"type": "gmm", "components": 2, "hidden": 64},
                "policy": {
                    "width": 32,
                    "heads": 2,
                    "num_points": 256,
                    "samples": 2,
                    "training": {"steps": 150, "batch_size": 4, "threads": 1},
                },
            }
        )
    )
    out = tmp_path / "run"
    proc = foci_here("run", recipe, "--out", out, "--json")
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    resolved = yaml.safe_load((out / "recipe.yaml").read_text())
    assert resolved["pose_estimator"]["type"] == "registration" and resolved["policy"]["labels"] == "estimated"
    assert resolved["policy"]["execution"]["planning_scene"] == "observed"
    demos = json.loads((out / "demos" / "push-cube.json").read_text())
    assert demos["env_info"]["env_id"] == "PushCube-v1"
    assert [e["success"] for e in demos["episodes"]] == [True]  # the example's expert pushed the cube home
    segments = json.loads((out / "segments" / "push-cube.json").read_text())["demos"][0]["segments"]
    assert [s["kind"] for s in segments] == ["GOI"] and segments[0]["t_goal"] > segments[0]["t_start"]
    rows = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines() if line.strip()]
    assert [r["episode"] for r in rows] == list(range(10)) and all(r["seed"] >= 10000 for r in rows)
    assert sum(r["success"] for r in rows) >= 8, [(r["seed"], r["failure"], r["reason"]) for r in rows]
    assert all(r["info"]["pushed_m"] > 0.05 for r in rows if r["success"])  # pushed, not found there
    # true state was read to score and to label failures, never to act (but for the masks of the
    # recipe's grounding, where it is the named `render-ids` upper bound)
    allowed = {"scoring", "failure-label"} | ({"gt-masks"} if resolved["grounding"]["type"] == "render-ids" else set())
    assert all(set(r["privileged_reads"]) <= allowed for r in rows)
    assert all(r["privileged_reads"].get("scoring", 0) >= 1 for r in rows)
    assert json.loads(proc.stdout)["results"]["tasks"]["push-cube"]["episodes"] == 10
    versions = json.loads((out / "versions.json").read_text())
    assert versions["plugins"]["policy"]["distribution"] == "foci"
    assert versions["tasks"]["push-cube"]["distribution"] == "foci-plugin-example"


def test_a_run_folder_names_its_tasks_distribution(installed_example, tmp_path):
    """versions.json records which distribution gave each task; with that package gone, `foci
    report` says in one line which task it was and what to install again."""
    import os

    env = dict(os.environ, PYTHONPATH=str(installed_example))
    recipe = tmp_path / "push.yaml"
    recipe.write_text("name: push\ntasks: [push-cube]\n")
    out = tmp_path / "run"
    made = run_foci("run", str(recipe), "--out", str(out), "--stage", "report", env=env)
    assert made.returncode == 0, made.stderr
    versions = json.loads((out / "versions.json").read_text())
    assert versions["tasks"] == {"push-cube": {"distribution": "foci-plugin-example", "version": "0.1.0"}}
    episode = {
        "run": 0,
        "episode": 0,
        "task": "push-cube",
        "seed": 10000,
        "success": True,
        "failure": None,
        "reason": "",
        "seconds": 1.0,
    }
    (out / "results.jsonl").write_text(json.dumps(episode) + "\n")
    gone = run_foci("report", str(out))  # the example uninstalled
    lines = [line for line in gone.stderr.splitlines() if line.strip()]
    assert gone.returncode == 2 and len(lines) == 1, gone.stderr
    assert "this run used task 'push-cube' (foci-plugin-example 0.1.0), which is not installed now" in " ".join(
        gone.stderr.split()
    )
    assert run_foci("report", str(out), env=env).returncode == 0
