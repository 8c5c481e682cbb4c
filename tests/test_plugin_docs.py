"""docs/plugins.md, tried as its reader would: its code blocks are written out as the package they
describe, installed with pip, and each part is used through the real `foci` command and the
registry. Its task block is the example package's file, which tests/test_example_plugin.py runs."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import numpy as np
import pytest

from tests.plugin_site import install_into
from tests.test_cli import run_foci

ROOT = Path(__file__).resolve().parents[1]
GUIDE = ROOT / "docs" / "plugins.md"
EXAMPLE_TASK = ROOT / "examples" / "foci-plugin-example" / "foci_example_plugin" / "push_cube.py"


def _blocks() -> list[tuple[str, str, str]]:
    """(language, file named just before the block or "", code) of every fenced block."""
    text = GUIDE.read_text()
    out, last_end = [], 0
    for match in re.finditer(r"```(\w+)\n(.*?)```", text, re.S):
        before = text[last_end : match.start()]
        named = re.findall(r"File `([^`]+)`", before)
        out.append((match.group(1), named[-1] if named else "", match.group(2)))
        last_end = match.end()
    return out


@pytest.fixture(scope="module")
def tail_package(tmp_path_factory) -> Path:
    """The guide's package written out and installed (pip, no dependencies: Foci is here)."""
    source = tmp_path_factory.mktemp("foci-tail")
    for language, name, code in _blocks():
        if language == "python" and name.startswith("foci_tail/"):
            path = source / name
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(code)
        elif language == "toml" and name == "pyproject.toml":
            (source / name).write_text(code)
    site = tmp_path_factory.mktemp("site")
    install_into(source, site)
    return site


def _env(site: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("FOCI_")}
    return dict(env, PYTHONPATH=str(site))


def test_every_python_block_is_a_file_of_the_package_or_the_example_task():
    blocks = [(name, code) for language, name, code in _blocks() if language == "python"]
    files = {name for name, _ in blocks if name}
    assert files == {
        "foci_tail/segmenter.py",
        "foci_tail/estimator.py",
        "foci_tail/commands.py",
        "foci_tail/__init__.py",
        str(EXAMPLE_TASK.relative_to(ROOT)),
    }
    (task,) = [code for name, code in blocks if name == str(EXAMPLE_TASK.relative_to(ROOT))]
    assert task == EXAMPLE_TASK.read_text(), "docs/plugins.md's task block differs from the example's file"


def test_the_guides_plugin_installs_and_lists_its_parts(tail_package):
    data = json.loads(run_foci("plugins", "--json", env=_env(tail_package), check=True).stdout)
    parts = {(p["kind"], p["name"]): p for p in data["plugins"]}
    tail = parts[("segmenter", "tail")]
    assert tail["distribution"] == "foci-tail" and tail["aliases"] == {"tail5": {"frames": 5}}
    assert tail["summary"] == "The last N frames of each subtask."  # the docstring's first line
    assert parts[("pose_estimator", "centroid")]["summary"].startswith("upright objects")
    hello = run_foci("tail-info", "--frames", "3", env=_env(tail_package), check=True)
    assert "the last 3 frames" in hello.stdout
    doctor = json.loads(run_foci("doctor", "--no-render", "--json", env=_env(tail_package)).stdout)
    assert any(c["source"] == "tail" and c["ok"] for c in doctor["checks"])


def test_the_guides_parts_work(tail_package, monkeypatch):
    from foci_core.errors import FociError
    from foci_core.geometry.symmetry import pose_error
    from foci_core.plugins.registry import load_registry
    from foci_perception.synthetic import cube, look_at_camera, random_resting_pose, synthetic_observation
    from foci_segmentation.synthetic import TASK, synthetic_demos

    monkeypatch.syspath_prepend(str(tail_package))
    monkeypatch.setenv("FOCI_PLUGINS", "tail")
    registry = load_registry()
    assert set(registry.distributions) == {"foci-tail"}

    demo = synthetic_demos(1, seed=2)[0][0]
    segments = registry.build("segmenter", "tail5").segment(demo, TASK)
    assert [(s.t_start, s.t_goal) for s in segments] == [(e - 5, e) for e in demo.subtask_ends]
    assert [s.kind for s in segments] == [s.kind for s in TASK.subtasks]

    estimator = registry.build("pose_estimator", "centroid")
    obj, rng = cube(), np.random.default_rng(4)
    camera = look_at_camera([0.55, 0.0, 0.5], [-0.05, 0.0, 0.05], 200, 150, np.radians(55))
    for _ in range(3):  # an upright cube anywhere on the table: found to within 3 mm
        truth = random_resting_pose(obj, rng)
        observation = synthetic_observation({"cube": (obj.mesh, truth)}, camera, 0.0005, rng)
        translation_error, _ = pose_error(estimator.estimate(observation, "cube", obj.mesh).pose, truth, "cube")
        assert translation_error < 0.003
    assert estimator.estimate(observation, "gripper").pose is observation.tcp_pose
    with pytest.raises(FociError, match="needs the mesh of 'cube'"):
        estimator.estimate(observation, "cube")


def test_a_run_folder_outlives_its_plugin(tail_package, tmp_path):
    recipe = tmp_path / "uses-tail.yaml"
    recipe.write_text("name: uses-tail\nsegmenter: {type: tail, frames: 12}\n")
    out = tmp_path / "run"
    made = run_foci("run", str(recipe), "--out", str(out), "--stage", "report", env=_env(tail_package))
    assert made.returncode == 0, made.stderr
    versions = json.loads((out / "versions.json").read_text())
    assert versions["plugins"]["segmenter"] == {"name": "tail", "distribution": "foci-tail", "version": "0.1.0"}
    episode = {
        "run": 0,
        "episode": 0,
        "task": "stack-cube",
        "seed": 10000,
        "success": True,
        "failure": None,
        "reason": "",
        "seconds": 1.0,
    }  # as an evaluation writes it
    (out / "results.jsonl").write_text(json.dumps(episode) + "\n")

    gone = run_foci("report", str(out), env=_env(Path("/nonexistent")))  # the plugin uninstalled
    assert gone.returncode == 2
    lines = [line for line in gone.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in gone.stderr
    assert "unknown segmenter 'tail'" in lines[0]
    assert "this run used segmenter 'tail' (foci-tail 0.1.0), which is not installed now" in " ".join(
        gone.stderr.split()
    )
    assert (out / "report.md").is_file()  # what was written stays

    again = run_foci("report", str(out), "--json", env=_env(tail_package))  # installed again
    assert again.returncode == 0, again.stderr
    assert json.loads(again.stdout)["tasks"]["stack-cube"]["episodes"] == 1


def test_the_expert_helpers_are_public_and_documented():
    """What a task plugin's expert may use is exported from `foci_maniskill`, has a docstring,
    and is in the guide's table of expert helpers; the example imports only from there."""
    import foci_maniskill

    table = GUIDE.read_text().split("### Expert helpers", 1)[1].split("\n## ", 1)[0]
    for name in foci_maniskill.EXPERT_HELPERS:
        helper = getattr(foci_maniskill, name)
        assert (helper.__doc__ or "").strip(), f"{name} has no docstring"
        assert f"`{name}" in table, f"{name} is not in docs/plugins.md's expert helpers"
        assert name in foci_maniskill.__all__
    imports = [line for line in EXAMPLE_TASK.read_text().splitlines() if line.startswith(("from ", "import "))]
    assert all(
        line.startswith(("from foci_core", "from foci_maniskill import", "from __future__", "import numpy"))
        for line in imports
    ), imports
