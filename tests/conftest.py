import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # makes `tests.toy_plugins` importable as a module path

# SwiftShader warns about every unsupported Vulkan struct; keep test logs readable.
os.environ.setdefault("SAPIEN_LOG_LEVEL", "error")


@pytest.fixture
def toy_registry(monkeypatch):
    """A registry with only the toy plugin: no entry points are loaded."""
    from foci_core.registry import load_registry
    from tests import toy_plugins

    monkeypatch.setenv("FOCI_DISABLE_PLUGIN_AUTOLOAD", "1")
    return load_registry(extra_plugins=[toy_plugins])


def simulator_or_skip(tasks: list[str]):
    """The simulator that runs `tasks`, built from the registry; the test is skipped (not
    failed) where its plugin is missing or cannot start on this machine."""
    from foci_core.errors import FociError
    from foci_core.registry import get_registry
    from foci_core.vulkan import configure_vulkan

    registry = get_registry()
    missing = [t for t in tasks if t not in registry.tasks]
    if missing:
        pytest.skip(f"tasks {missing} are not registered (simulator plugin not available)")
    name = registry.task(tasks[0]).simulator
    if name not in registry.names("simulator"):
        pytest.skip(f"simulator '{name}' is not registered")
    configure_vulkan()  # before SAPIEN loads: point it at a Vulkan driver
    try:
        return registry.build("simulator", name)
    except FociError as exc:
        pytest.skip(f"simulator '{name}' cannot be built here: {exc}")


@pytest.fixture(scope="session")
def fetch_simulator():
    """ManiSkill with the Fetch (`simulator.robot: fetch`), warm for the whole session."""
    from foci_core.errors import FociError
    from foci_core.registry import get_registry
    from foci_core.vulkan import configure_vulkan

    registry = get_registry()
    if "maniskill" not in registry.names("simulator"):
        pytest.skip("simulator 'maniskill' is not registered")
    configure_vulkan()
    try:
        sim = registry.build("simulator", "maniskill", {"robot": "fetch"})
    except FociError as exc:
        pytest.skip(f"the maniskill simulator cannot be built here: {exc}")
    yield sim
    sim.close()


SMALL_GT_STACK_CUBE = {
    "name": "small-gt-stack-cube",
    "tasks": ["stack-cube"],
    "demos": {"count": 1, "seed": 0},
    "evaluation": {"episodes": 1, "runs": 1, "seed": 10000, "plot_episodes": []},
    "simulator": {"type": "maniskill"},
    "segmenter": {"type": "pelt"},
    "pose_estimator": {"type": "gt"},
    "pointcloud_encoder": {"type": "pointnet2"},
    "text_encoder": {"type": "hash"},
    "goal_head": {"type": "gmm", "components": 2, "hidden": 64},
    "planner": {"type": "fcl-rrt"},
    "embodiment": {"type": "panda"},
    "policy": {"type": "foci", "width": 32, "heads": 2, "num_points": 256, "samples": 2,
               "training": {"steps": 600, "batch_size": 4, "threads": 1}},
}


@pytest.fixture(scope="session")
def panda_stack_cube_run(tmp_path_factory):
    """A small Foci policy trained on one Panda demo of stack-cube with gt poses (`foci train`):
    (recipe dict, run folder)."""
    import subprocess

    import yaml

    from tests.test_cli import FOCI

    tmp = tmp_path_factory.mktemp("panda-run")
    recipe = tmp / "recipe.yaml"
    recipe.write_text(yaml.safe_dump(SMALL_GT_STACK_CUBE, sort_keys=False))
    out = tmp / "run"
    proc = subprocess.run([FOCI, "train", str(recipe), "--out", str(out)], capture_output=True, text=True,
                          timeout=1500)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return SMALL_GT_STACK_CUBE, out
