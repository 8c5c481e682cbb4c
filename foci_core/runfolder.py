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
from pathlib import Path
from typing import Any

from .doctor import CORE_LIBRARIES, versions_of
from .files import check_output_folder, write_json_atomic, write_text_atomic
from .recipe import Recipe


def library_versions() -> dict[str, str | None]:
    """Versions of core's libraries and of those each plugin says its parts use."""
    from .registry import get_registry

    out = versions_of(CORE_LIBRARIES)
    for _, answer in get_registry().call_each("foci_run_versions"):
        if isinstance(answer, dict):  # anything else is ignored: a record must not stop a run
            out.update({str(k): (None if v is None else str(v)) for k, v in answer.items()})
    return out


def versions_record(recipe: Recipe) -> dict[str, Any]:
    """What made a run: Foci, Python, the libraries (core's, and those each plugin names through
    `foci_run_versions`) and each part's plugin distribution and version."""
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


# Recipe keys a run may change and still resume: more episodes or runs extend the results
# (along the same seed list, foci_core.episodes); the executor changes where episodes run, not
# what they give.
RESUMABLE_KEYS = ("evaluation.episodes", "evaluation.runs", "evaluation.plot_episodes",
                  "evaluation.video_episodes")
RESUMABLE_SECTIONS = ("executor",)
# What a run folder holds that a resume would reuse.
STAGE_OUTPUTS = ("results.jsonl", "checkpoints", "demos", "segments")


def _holds_output(path: Path) -> bool:
    """An empty file or folder (an evaluation that failed before its first episode) holds nothing."""
    if path.is_dir():
        return any(path.iterdir())
    return path.is_file() and path.stat().st_size > 0


def recipe_differences(old: Any, new: Any, prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two resolved recipes (as plain data)."""
    if isinstance(old, dict) and isinstance(new, dict):
        out: list[str] = []
        for key in sorted(set(old) | set(new), key=str):
            out += recipe_differences(old.get(key), new.get(key), f"{prefix}{key}.")
        return out
    return [] if old == new else [prefix.rstrip(".")]


def check_resumable(recipe: Recipe, out: Path) -> None:
    """Refuse to resume in `out` when what it holds came from another recipe: its results would
    be reused as if they were this recipe's (an evaluation under other perturbations, say)."""
    import yaml

    from .errors import RecipeError

    stored = out / "recipe.yaml"
    if not stored.is_file() or not any(_holds_output(out / name) for name in STAGE_OUTPUTS):
        return
    try:
        old = yaml.safe_load(stored.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError):
        old = None
    changed = [k for k in recipe_differences(old if isinstance(old, dict) else {}, yaml.safe_load(recipe.to_yaml()))
               if k not in RESUMABLE_KEYS and k.split(".")[0] not in RESUMABLE_SECTIONS]
    if changed:
        more = f" (and {len(changed) - 1} more)" if len(changed) > 1 else ""
        raise RecipeError(f"{out} holds results of another recipe: '{changed[0]}' differs{more}; "
                          f"pass --fresh to discard them, or --out for another folder")


def prepare_run_dir(recipe: Recipe, out: Path, fresh: bool = False) -> Path:
    """Create `out` and write recipe.yaml and versions.json into it (overwriting both), after
    checking that it resumes the same recipe (unless `fresh`: earlier results are discarded)."""
    check_output_folder(out)
    if not fresh:
        check_resumable(recipe, out)
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "recipe.yaml", recipe.to_yaml())
    write_json_atomic(out / "versions.json", versions_record(recipe))
    return out


def write_json(path: Path, data: Any) -> None:
    """Write JSON atomically, so an interrupted run never leaves half a file."""
    write_json_atomic(path, data)


def missing_parts(run_dir: Path) -> list[str]:
    """The parts a run folder's versions.json records that no installed plugin provides now,
    each as "segmenter 'tail' (foci-tail 0.1.0)": what to install again to use the folder."""
    from .registry import get_registry

    try:
        recorded = json.loads((Path(run_dir) / "versions.json").read_text()).get("plugins", {})
    except (OSError, ValueError, AttributeError):
        return []
    registry = get_registry()
    out = []
    for kind, part in recorded.items() if isinstance(recorded, dict) else []:
        if not isinstance(part, dict) or kind not in registry.plugins:
            continue
        if part.get("name") not in registry.plugins[kind]:
            source = f"{part.get('distribution', '?')} {part.get('version', '')}".strip()
            out.append(f"{kind} '{part.get('name')}' ({source})")
    return out
