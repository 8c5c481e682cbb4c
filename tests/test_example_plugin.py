"""A third-party plugin package appears after `pip install`, with no change to Foci."""

import importlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from foci_core.se3 import Pose
from foci_core.types import Demo
from tests.test_cli import run_foci
from tests.toy_plugins import TOY_TASK

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "foci-plugin-example"


@pytest.fixture(scope="module")
def installed_example(tmp_path_factory):
    target = tmp_path_factory.mktemp("site")
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                    "--target", str(target), str(EXAMPLE)], check=True, capture_output=True, timeout=300)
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
    from foci_core.registry import load_registry

    registry = load_registry()
    segmenter = registry.build("segmenter", "last-half")
    steps = 40
    demo = Demo(task="toy-stack", seed=0, tcp_poses=Pose.identity((steps,)),
                gripper_closed=np.zeros(steps, bool), qpos=np.zeros((steps, 7)),
                object_poses={}, subtask_ends=[20, 39], observations={}, success=True)
    segments = segmenter.segment(demo, TOY_TASK)
    assert [(s.t_start, s.t_goal) for s in segments] == [(10, 20), (30, 39)]
