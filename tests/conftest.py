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
