"""Run folders: every run writes its resolved recipe and the versions of what it used.

    runs/<recipe-name>/
      recipe.yaml        the resolved recipe (every default filled in)
      versions.json      Foci, Python, key libraries, and each part's plugin distribution/version
      ...                stage outputs (demos/, segments/, checkpoints/, results.jsonl, report.md)
"""

from __future__ import annotations

import json
import platform
import sys
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path
from typing import Any

from .recipe import Recipe

LIBRARIES = ("numpy", "torch", "sapien", "mani-skill", "open3d", "pin", "python-fcl", "ruptures",
             "pydantic", "pluggy")


def library_versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {}
    for name in LIBRARIES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def versions_record(recipe: Recipe) -> dict[str, Any]:
    from . import __version__

    return {
        "foci": __version__,
        "python": platform.python_version(),
        "platform": platform.platform(),
        "executable": sys.executable,
        "libraries": library_versions(),
        "plugins": recipe.plugin_versions(),
        "written": datetime.now(timezone.utc).isoformat(timespec="seconds"),
    }


def default_run_dir(recipe: Recipe, root: Path = Path("runs")) -> Path:
    return root / recipe.name


def prepare_run_dir(recipe: Recipe, out: Path) -> Path:
    """Create `out` and write recipe.yaml and versions.json into it (overwriting both)."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "recipe.yaml").write_text(recipe.to_yaml())
    (out / "versions.json").write_text(json.dumps(versions_record(recipe), indent=2) + "\n")
    return out


def write_json(path: Path, data: Any) -> None:
    """Write JSON atomically, so an interrupted run never leaves half a file."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, default=str) + "\n")
    tmp.replace(path)
