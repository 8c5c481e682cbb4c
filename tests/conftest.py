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
