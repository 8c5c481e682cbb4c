import os
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests import file_order

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # makes `tests.toy_plugins` importable as a module path

# SAPIEN's own log lines (the driver's are filtered by foci_maniskill.quiet); keep test logs readable.
os.environ.setdefault("SAPIEN_LOG_LEVEL", "error")


@pytest.fixture
def toy_registry(monkeypatch):
    """A registry with only the toy plugin: no entry points are loaded. The process-wide registry
    is put back after: code under test that refreshes it here would cache one with no plugins."""
    from foci_core.plugins import registry as registry_module
    from tests import toy_plugins

    kept = registry_module._CACHED
    monkeypatch.setenv("FOCI_DISABLE_PLUGIN_AUTOLOAD", "1")
    yield registry_module.load_registry(extra_plugins=[toy_plugins])
    registry_module._CACHED = kept


# ------------------------------------------------------------------ one warm simulator
# Starting SAPIEN's renderer costs once per process (SwiftShader compiles the camera's shaders:
# half a minute on an idle 2-core machine, minutes under load), then a new simulator or env costs
# seconds. So every test that needs the default simulator shares one, and the tests of whole
# commands run them in this process (`foci_here`) unless they must be a process of their own (to
# be killed or interrupted).

_SHARED: dict[str, object] = {}


def _default_simulator():
    """The session's default-config simulator (built on first use), or a skip where its plugin
    is missing or cannot start on this machine."""
    from foci_core.errors import FociError
    from foci_core.plugins.registry import get_registry

    if "maniskill" not in _SHARED:
        registry = get_registry()
        if "maniskill" not in registry.names("simulator"):
            pytest.skip("simulator 'maniskill' is not registered")
        try:
            _SHARED["maniskill"] = registry.build("simulator", "maniskill")
        except FociError as exc:
            pytest.skip(f"simulator 'maniskill' cannot be built here: {exc}")
    return _SHARED["maniskill"]


@pytest.fixture(scope="session")
def maniskill():
    """The shared default-config `maniskill` simulator (closed when the session ends)."""
    sim = _default_simulator()
    yield sim


def pytest_sessionfinish(session, exitstatus):
    sim = _SHARED.pop("maniskill", None)
    if sim is not None:
        sim.close()
    if _RECORDER is not None and not hasattr(session.config, "workerinput"):  # the controller
        _RECORDER.save()


_RECORDER = file_order.Recorder() if file_order.recording() else None


def pytest_collection_modifyitems(config, items):
    file_order.longest_first(items)


def pytest_runtest_logreport(report):
    if _RECORDER is not None:
        _RECORDER.add(report)


def simulator_or_skip(tasks: list[str]):
    """The shared simulator, for tests of `tasks`; the test is skipped (not failed) where the
    tasks or the simulator's plugin are missing or it cannot start on this machine. Do not close it."""
    from foci_core.plugins.registry import get_registry

    registry = get_registry()
    missing = [t for t in tasks if t not in registry.tasks]
    if missing:
        pytest.skip(f"tasks {missing} are not registered (simulator plugin not available)")
    names = {registry.task(t).simulator for t in tasks}
    if names != {"maniskill"}:
        pytest.skip(f"tasks {tasks} run on {sorted(names)}, not the shared maniskill simulator")
    return _default_simulator()


@dataclass
class Ran:
    """What a `foci` call gave: as a subprocess's CompletedProcess would."""

    returncode: int
    stdout: str
    stderr: str


def foci_here(*args: str) -> Ran:
    """`foci ARGS` in this process, through the typer app the `foci` executable runs, so that a
    test of a whole command shares the process's warm renderer. An exception the app lets through
    (a fault of Foci itself) is raised here, with its traceback."""
    import torch
    from typer.testing import CliRunner

    from foci_cli.app import app

    threads = torch.get_num_threads()  # a policy sets its own; the next test gets the default back
    try:
        result = CliRunner().invoke(app, [str(a) for a in args])
    finally:
        torch.set_num_threads(threads)
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    return Ran(result.exit_code, result.stdout, result.stderr)


@pytest.fixture(scope="session")
def fetch_simulator():
    """ManiSkill with the Fetch (`simulator.robot: fetch`), warm for the whole session."""
    from foci_core.errors import FociError
    from foci_core.plugins.registry import get_registry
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
    "policy": {
        "type": "foci",
        "width": 32,
        "heads": 2,
        "num_points": 256,
        "samples": 2,
        "training": {"steps": 600, "batch_size": 4, "threads": 1},
    },
}


@pytest.fixture(scope="session")
def panda_stack_cube_run(tmp_path_factory):
    """A small Foci policy trained on one Panda demo of stack-cube with gt poses (`foci train`):
    (recipe dict, run folder)."""
    import yaml

    tmp = tmp_path_factory.mktemp("panda-run")
    recipe = tmp / "recipe.yaml"
    recipe.write_text(yaml.safe_dump(SMALL_GT_STACK_CUBE, sort_keys=False))
    out = tmp / "run"
    proc = foci_here("train", recipe, "--out", out)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return SMALL_GT_STACK_CUBE, out


# ------------------------------------------------------------------ the toy-play policy
# tests.toy_play: a small real policy that plays an episode without a simulator, for tests of
# whole evaluations (run folders, locks, signals).

_PLAY: dict[str, object] = {}


@pytest.fixture
def play(monkeypatch):
    """The installed plugins and `toy-play`, as the registry of the `foci` command run here."""
    import foci_core.plugins.registry as registry_module
    from foci_core.plugins.registry import load_registry
    from tests import toy_play

    if "play" not in _PLAY:
        registry = load_registry(extra_plugins=[toy_play])
        if "stack-cube" not in registry.tasks:
            pytest.skip("task 'stack-cube' is not registered (simulator plugin not available)")
        _PLAY["play"] = registry
    monkeypatch.setattr(registry_module, "_CACHED", _PLAY["play"])
    monkeypatch.delenv("FOCI_DEBUG", raising=False)
    return _PLAY["play"]


@pytest.fixture(scope="module")
def play_env(tmp_path_factory) -> dict[str, str]:
    """The environment of a `foci` subprocess that finds `toy-play` (by a fake distribution)."""
    from tests import toy_play

    env = {k: v for k, v in os.environ.items() if not k.startswith("FOCI_")}
    return {**env, **toy_play.toy_play_site(tmp_path_factory.mktemp("site"), ROOT)}
