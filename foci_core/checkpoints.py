"""What a trained checkpoint knows about itself, written by the pipeline around `policy.train`
and checked before `policy.load`, whatever the policy writes inside its folder:

    <run>/checkpoints/<task>/
      checkpoint.json   task, policy, the model settings it was trained with, and the run
                        (recipe name, demos, segmenter, pose estimator) it came from
      recipe.yaml, versions.json   copies from the run folder
      DONE              written last: the checkpoint path, relative to this folder
      ...               the policy's own files

Evaluating a checkpoint on another task, or with a recipe whose model settings differ from
the ones it was trained with, is refused in one line naming the first differing key. Every
reference inside a run folder is relative, so a copied or moved run folder still works.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from .errors import DataFileError, FociError
from .files import write_json_atomic, write_text_atomic
from .recipe import Recipe

RECORD = "checkpoint.json"
MARKER = "DONE"
RECORD_FORMAT = "foci-checkpoint"
# The parts that make up the learned model; the policy's own parameters join them, less the
# ones its config declares as evaluation settings (`PolicyConfig.evaluation_settings`).
MODEL_PARTS = ("pointcloud_encoder", "text_encoder", "goal_head")
# What the training data came from: recorded, not enforced (an evaluation may well use
# another pose estimator, to measure the effect of its errors).
TRAINING_DATA = ("segmenter", "pose_estimator", "embodiment")


def _without(data: dict[str, Any], dotted: str) -> None:
    head, _, rest = dotted.partition(".")
    if rest and isinstance(data.get(head), dict):
        _without(data[head], rest)
    elif not rest:
        data.pop(head, None)


def model_settings(recipe: Recipe) -> dict[str, Any]:
    """The settings a checkpoint of `recipe` is bound to: the policy (its plugin and every
    parameter but its evaluation settings) and the model parts, as resolved."""
    policy = recipe.parts["policy"]
    settings: dict[str, Any] = {"policy": {"type": policy.canonical, **policy.config.model_dump(mode="json")}}
    for dotted in getattr(type(policy.config), "evaluation_settings", ()):
        _without(settings["policy"], dotted)
    for kind in MODEL_PARTS:
        part = recipe.parts[kind]
        settings[kind] = {"type": part.canonical, **part.config.model_dump(mode="json")}
    return settings


def write_record(checkpoint_dir: Path, recipe: Recipe, tasks: list[str], run_dir: Path) -> None:
    """Before training: what this checkpoint is (the pipeline calls it for every policy); `tasks`
    are the tasks it learns (one, or all of a multi-task policy's)."""
    resolved = recipe.resolved()
    write_json_atomic(checkpoint_dir / RECORD, {
        "format": RECORD_FORMAT, "tasks": list(tasks), "policy": recipe.parts["policy"].canonical,
        "model": model_settings(recipe),
        "run": {"recipe": recipe.name, "folder": Path(run_dir).name, "demos": resolved["demos"],
                **{k: resolved[k] for k in TRAINING_DATA}},
    })


def mark_done(checkpoint_dir: Path, path: Path) -> str:
    """After training: DONE names the checkpoint relative to its own folder (`.`, or
    `../all-tasks` for a task of a shared checkpoint), so the run folder can move."""
    checkpoint_dir, path = Path(checkpoint_dir), Path(path)
    relative = Path(os.path.relpath(path.resolve(), checkpoint_dir.resolve())).as_posix()
    write_text_atomic(checkpoint_dir / MARKER, relative + "\n")
    return relative


def resolve_marker(checkpoint_dir: Path) -> Path:
    """The checkpoint a DONE marker names, read relative to its own folder. Markers of older
    runs hold a path relative to where the run was started, or absolute; if that is gone
    (the folder was moved), the marker's folder is the checkpoint."""
    checkpoint_dir = Path(checkpoint_dir)
    try:
        text = (checkpoint_dir / MARKER).read_text(encoding="utf-8").strip()
    except (OSError, UnicodeDecodeError) as exc:
        raise DataFileError(f"{checkpoint_dir / MARKER}: unreadable ({exc})") from None
    named = Path(text or ".")
    if not named.is_absolute():
        inside = checkpoint_dir / named
        if inside.exists():
            return inside
    elif named.exists():
        return named
    return checkpoint_dir


def read_record(checkpoint_dir: Path) -> dict[str, Any] | None:
    """checkpoint.json, or None for a checkpoint older than it."""
    path = Path(checkpoint_dir) / RECORD
    if not path.is_file():
        return None
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise DataFileError(f"{path}: not readable JSON ({type(exc).__name__}); the checkpoint's "
                            "record is damaged: train again with --fresh") from None
    if not isinstance(record, dict) or record.get("format") != RECORD_FORMAT:
        raise DataFileError(f"{path}: not a Foci checkpoint record")
    return record


def _first_difference(old: Any, new: Any, prefix: str = "") -> str | None:
    if isinstance(old, dict) and isinstance(new, dict):
        for key in sorted(set(old) | set(new), key=str):
            found = _first_difference(old.get(key), new.get(key), f"{prefix}{key}.")
            if found:
                return found
        return None
    return None if old == new else prefix.rstrip(".")


def _value_at(data: Any, dotted: str) -> Any:
    for key in dotted.split("."):
        data = data.get(key) if isinstance(data, dict) else None
    return data


def check_checkpoint(checkpoint_dir: Path, recipe: Recipe, task: str) -> None:
    """Refuse, in one line, a checkpoint trained on another task or with other model settings
    than `recipe` states. A task's folder whose DONE names a shared checkpoint is checked by
    that checkpoint's record."""
    record = read_record(checkpoint_dir)
    if record is None and (Path(checkpoint_dir) / MARKER).is_file():
        record = read_record(resolve_marker(checkpoint_dir))
    if record is None:
        return  # trained before checkpoints recorded themselves: nothing to compare with
    trained_on = list(record.get("tasks") or [])
    if task not in trained_on:
        learnt = ", ".join(f"'{t}'" for t in trained_on) or "no task"
        raise FociError(f"checkpoint {checkpoint_dir} was trained on task {learnt}; the recipe "
                        f"evaluates it on '{task}': give the checkpoint of '{task}'")
    differing = _first_difference(record.get("model", {}), model_settings(recipe))
    if differing:
        ours = _value_at(model_settings(recipe), differing)
        theirs = _value_at(record.get("model", {}), differing)
        raise FociError(f"checkpoint {checkpoint_dir} was trained with {differing}={theirs!r}, the recipe "
                        f"says {ours!r}: evaluate it with the recipe it was trained with "
                        f"({Path(checkpoint_dir) / 'recipe.yaml'}), or train again")
