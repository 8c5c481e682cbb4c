"""What a trained checkpoint knows about itself, written by the pipeline around `policy.train`
and checked before `policy.load`, whatever the policy writes inside its folder:

    <run>/checkpoints/<task>/
      checkpoint.json   task, policy, the model settings it was trained with, and the run
                        (recipe name, demos, segmenter, pose estimator) it came from
      recipe.yaml, versions.json   copies from the run folder
      DONE              written last: the checkpoint path, relative to this folder, and
                        the content digest of the record it was marked done with
      ...               the policy's own files

Evaluating a checkpoint on another task, or with a recipe whose model settings differ from
the ones it was trained with, is refused in one line naming the first differing key. Every
reference inside a run folder is relative, so a copied or moved run folder still works.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from collections.abc import Collection
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from foci_core.errors import DataFileError, FociError
from foci_core.files import file_sha256, read_json_record, write_json_atomic, write_text_atomic
from foci_core.recipes.recipe import Recipe
from foci_core.running.built_parts import Parts

RECORD = "checkpoint.json"
MARKER = "DONE"
RECORD_FORMAT = "foci-checkpoint"
FILES = "files"  # in the record: relative path -> sha256 of each file the policy wrote
# DONE's second line: the record's own digest, so a record removed or edited after training is
# found too (markers written before it have the path line only)
MARKED_RECORD = f"{RECORD} sha256 "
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


def write_record(
    checkpoint_dir: Path, recipe: Recipe, tasks: list[str], run_dir: Path, made_from: dict[str, str] | None = None
) -> None:
    """Before training: what this checkpoint is (the pipeline calls it for every policy); `tasks`
    are the tasks it learns (one, or all of a multi-task policy's), `made_from` the content
    digest of each task's demos."""
    resolved = recipe.resolved()
    write_json_atomic(
        checkpoint_dir / RECORD,
        {
            "format": RECORD_FORMAT,
            "tasks": list(tasks),
            "policy": recipe.parts["policy"].canonical,
            "model": model_settings(recipe),
            "run": {
                "recipe": recipe.name,
                "folder": Path(run_dir).name,
                "demos": resolved["demos"],
                **{k: resolved[k] for k in TRAINING_DATA},
            },
            **({"made_from": dict(made_from)} if made_from is not None else {}),
        },
    )


def clear_for_training(checkpoint_dir: Path, made_from: dict[str, str], fresh: bool = False) -> bool:
    """Before training into `checkpoint_dir`: empty it when what it holds is not to be resumed
    (`fresh`, a finished training being made again, or an interrupted one of other demos), so
    that a policy never resumes from another training's snapshot. Run folders inside it (an
    evaluation's) are kept: their results name the checkpoint that played them. True when
    something was removed."""
    import shutil

    checkpoint_dir = Path(checkpoint_dir)
    if not checkpoint_dir.is_dir():
        return False
    try:
        record = read_record(checkpoint_dir)
    except DataFileError:
        record = None  # damaged: nothing in it is worth resuming
    other_demos = record is not None and record.get("made_from") not in (None, made_from)
    damaged = record is None and (checkpoint_dir / RECORD).exists()
    if not (fresh or (checkpoint_dir / MARKER).exists() or other_demos or damaged):
        return False
    removed = False
    for entry in checkpoint_dir.iterdir():
        if entry.is_dir() and (entry / "recipe.yaml").is_file():
            continue
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry)
        else:
            entry.unlink()
        removed = True
    return removed


def start_training(checkpoint_dir: Path, run_dir: Path, recipe: Recipe, made_from: dict[str, str], fresh: bool) -> None:
    """Make `checkpoint_dir` ready for a training of the tasks of `made_from` (task -> demos
    digest): cleared where it is made again or from other demos (never resumed from another's
    snapshot), with the run's recipe.yaml and versions.json and the record of what made it, so
    that the checkpoint can be evaluated and checked on its own."""
    clear_for_training(checkpoint_dir, made_from, fresh=fresh)
    checkpoint_dir.mkdir(parents=True, exist_ok=True)
    for name in ("recipe.yaml", "versions.json"):
        write_text_atomic(checkpoint_dir / name, (run_dir / name).read_text(encoding="utf-8"))
    write_record(checkpoint_dir, recipe, list(made_from), run_dir, made_from)


def finish_training(
    checkpoint_dir: Path, path: Path, started: float, made_from: dict[str, str], segments: dict[str, str]
) -> None:
    """Record a finished training (its tasks, seconds since `started` by `time.perf_counter`,
    demos and the digest of the segments record each task was learnt by) and mark it done."""
    write_json_atomic(
        checkpoint_dir / "training.json",
        {
            "tasks": list(made_from),
            "seconds": round(time.perf_counter() - started, 2),
            "made_from": made_from,
            "segments": segments,
        },
    )
    mark_done(checkpoint_dir, path)


def _skipped(relative: Path) -> bool:
    """Files of a checkpoint folder that are not the checkpoint: its record and marker, hidden
    (temporary) files, and run folders an evaluation wrote inside it (`foci eval` defaults to
    <checkpoint>/eval)."""
    return relative.as_posix() in (RECORD, MARKER) or any(p.startswith(".") for p in relative.parts)


def file_digests(folder: Path) -> dict[str, str]:
    """Relative path -> sha256 of every file the checkpoint in `folder` is made of."""
    folder = Path(folder)
    # a folder inside with a recipe of its own is a run folder (an evaluation's), not the checkpoint
    evaluations = {
        p.parent
        for name in ("recipe.yaml", "results.jsonl", "seeds.json", ".foci-lock")
        for p in folder.rglob(name)
        if p.parent != folder
    }
    out: dict[str, str] = {}
    for path in sorted(folder.rglob("*")):
        relative = path.relative_to(folder)
        if not path.is_file() or _skipped(relative) or any(e in path.parents for e in evaluations):
            continue
        out[relative.as_posix()] = file_sha256(path)
    return out


def _first_non_finite(data: Any, at: str = "") -> str | None:
    if isinstance(data, float) and not math.isfinite(data):
        return f"{at or 'the value'} = {data}"
    items: Any
    if isinstance(data, dict):
        items = data.items()
    elif isinstance(data, list):
        items = enumerate(data)
    else:
        return None
    for key, value in items:
        found = _first_non_finite(value, f"{at}.{key}" if at else str(key))
        if found:
            return found
    return None


def non_finite_number(folder: Path) -> str | None:
    """The first NaN or infinite number in the JSON files a policy wrote into its checkpoint
    (its metrics, its manifest), as "FILE: KEY = nan"; None when every number is finite."""
    folder = Path(folder)
    for path in sorted(folder.rglob("*.json")):
        relative = path.relative_to(folder)
        if _skipped(relative):
            continue
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue  # not JSON: the policy's own format
        found = _first_non_finite(data)
        if found:
            return f"{relative.as_posix()}: {found}"
    return None


def mark_done(checkpoint_dir: Path, path: Path) -> str:
    """After training: the record gets the content digest of every file the policy wrote (so
    a file swapped, edited or from another run is found before it is loaded), then DONE names
    the checkpoint relative to its own folder (`.`, or `../all-tasks` for a task of a shared
    checkpoint), so the run folder can move."""
    checkpoint_dir, path = Path(checkpoint_dir), Path(path)
    record = read_record(checkpoint_dir)
    own, target = checkpoint_dir.resolve(), path.resolve()
    if record is not None and target != own and own not in target.parents:
        # a task's folder made a pointer to a shared checkpoint: a record left in it from an
        # earlier training describes files that are no longer the checkpoint
        (checkpoint_dir / RECORD).unlink()
        record = None
    if record is not None:
        bad = non_finite_number(checkpoint_dir)
        if bad is not None:
            raise FociError(
                f"training gave a checkpoint with {bad}; it is not marked done: look for NaN or "
                "infinite values in the demos, or lower the learning rate"
            )
        write_json_atomic(checkpoint_dir / RECORD, {**record, FILES: file_digests(checkpoint_dir)})
    relative = Path(os.path.relpath(target, own)).as_posix()
    # the record the evaluation will check: this folder's, or (a task of a shared checkpoint) the
    # one of the folder the marker names
    checked = checkpoint_dir if record is not None else (path if path.is_dir() else path.parent)
    seal = f"{MARKED_RECORD}{file_sha256(checked / RECORD)}\n" if (checked / RECORD).is_file() else ""
    write_text_atomic(checkpoint_dir / MARKER, relative + "\n" + seal)
    return relative


def verify_files(checkpoint_dir: Path) -> None:
    """Refuse, in one line, a checkpoint whose files are not the ones it recorded when it was
    trained: one missing, changed, swapped with another, or a file naming another run's models."""
    checkpoint_dir = Path(checkpoint_dir)
    record = read_record(checkpoint_dir)
    recorded = (record or {}).get(FILES)
    if recorded is None:
        return  # trained before checkpoints recorded their files
    if not isinstance(recorded, dict) or not all(isinstance(v, str) for v in recorded.values()):
        raise DataFileError(
            f"{checkpoint_dir / RECORD}: '{FILES}' is not a mapping of file to digest; the "
            "record is damaged: train again with --fresh"
        )
    for name, digest in sorted(recorded.items()):
        # each recorded file itself, wherever it lies (not what a walk of the folder finds now)
        path = checkpoint_dir / name
        if path.exists() and not path.is_file():
            raise DataFileError(
                f"checkpoint {checkpoint_dir}: {name} is not a file (the checkpoint was trained with a "
                "file there): restore it, or train again with --fresh"
            )
        if not path.is_file():
            raise DataFileError(
                f"checkpoint {checkpoint_dir}: {name} is missing, and the checkpoint was "
                "trained with it: restore it, or train again with --fresh"
            )
        now = file_sha256(path)
        if now != digest:
            twin = next((other for other, d in recorded.items() if d == now and other != name), None)
            how = f"it holds what {twin} held" if twin else "its content differs"
            raise DataFileError(
                f"checkpoint {checkpoint_dir}: {name} is not the file it was trained with "
                f"({how}; content digest {now[:12]}, recorded {digest[:12]}): "
                "restore it, or train again with --fresh"
            )


def checkpoint_digest(checkpoint: Path) -> str:
    """What a checkpoint is, in short: the digest of its recorded files (or, for one trained
    before they were recorded, of the files it holds)."""
    checkpoint = Path(checkpoint)
    record = read_record(checkpoint) if checkpoint.is_dir() else None
    files = (record or {}).get(FILES)
    if not isinstance(files, dict):
        if checkpoint.is_file():
            files = {checkpoint.name: hashlib.sha256(checkpoint.read_bytes()).hexdigest()}
        else:
            files = file_digests(checkpoint)
    return hashlib.sha256(json.dumps(files, sort_keys=True).encode()).hexdigest()[:16]


def resolve_marker(checkpoint_dir: Path) -> Path:
    """The checkpoint a DONE marker names, read relative to its own folder. Markers of older
    runs hold a path relative to where the run was started, or absolute; if that is gone
    (the folder was moved), the marker's folder is the checkpoint."""
    checkpoint_dir = Path(checkpoint_dir)
    lines = _marker_lines(checkpoint_dir)
    named = Path((lines[0].strip() if lines else "") or ".")
    if not named.is_absolute():
        inside = checkpoint_dir / named
        if inside.exists():
            return inside
    elif named.exists():
        return named
    return checkpoint_dir


def _marker_lines(checkpoint_dir: Path) -> list[str]:
    try:
        return (Path(checkpoint_dir) / MARKER).read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise DataFileError(f"{Path(checkpoint_dir) / MARKER}: unreadable ({exc})") from None


def marked_record_digest(checkpoint_dir: Path) -> str | None:
    """The digest of the record DONE was written with; None without DONE, or for a marker
    written before markers carried it."""
    if not (Path(checkpoint_dir) / MARKER).is_file():
        return None
    for line in _marker_lines(checkpoint_dir)[1:]:
        if line.startswith(MARKED_RECORD):
            return line[len(MARKED_RECORD) :].strip()
    return None


def _check_marker(marked_in: Path, checked: Path, record: dict[str, Any] | None) -> None:
    """DONE in `marked_in` against the folder `checked` whose record is read: the record must be
    the one DONE was written with, and a folder with a record of its own marks only itself (or
    a file in it) as its checkpoint."""
    done = marked_in / MARKER
    if not done.is_file():
        return
    if checked == marked_in and record is not None:
        target, own = resolve_marker(marked_in).resolve(), marked_in.resolve()
        if target != own and own not in target.parents:
            raise DataFileError(
                f"{done} names {target}, not this checkpoint's own files: DONE is damaged or "
                "was copied from another checkpoint; restore it, or train again with --fresh"
            )
    sealed = marked_record_digest(marked_in)
    if sealed is None:
        return  # marked done before markers carried the record's digest
    where = "" if checked == marked_in else f" (named by {done})"
    if record is None:
        raise DataFileError(
            f"checkpoint {checked}{where}: {RECORD} is missing, and the checkpoint was marked done "
            "with it: restore it, or train again with --fresh"
        )
    now = file_sha256(checked / RECORD)
    if now != sealed:
        raise DataFileError(
            f"checkpoint {checked}{where}: {RECORD} is not the record it was marked done with "
            f"(content digest {now[:12]}, {done} says {sealed[:12]}): restore it, or train again with --fresh"
        )


def read_record(checkpoint_dir: Path) -> dict[str, Any] | None:
    """checkpoint.json, or None for a checkpoint older than it."""
    path = Path(checkpoint_dir) / RECORD
    if not path.is_file():
        return None
    record = read_json_record(path, "the checkpoint's record is damaged: train again with --fresh")
    if not isinstance(record, dict) or record.get("format") != RECORD_FORMAT:
        raise DataFileError(
            f"{path}: not a Foci checkpoint record (expected a JSON object with format '{RECORD_FORMAT}')"
        )
    for key, kind, expected in (("tasks", list, "a list of task names"), ("model", dict, "a mapping of settings")):
        if key in record and not isinstance(record[key], kind):
            raise DataFileError(
                f"{path}: '{key}' is {type(record[key]).__name__}, expected {expected}; the "
                "checkpoint's record is damaged: train again with --fresh"
            )
    if not all(isinstance(t, str) for t in record.get("tasks") or []):
        raise DataFileError(
            f"{path}: 'tasks' holds something other than task names; the checkpoint's record "
            "is damaged: train again with --fresh"
        )
    return record


def _first_difference(old: Any, new: Any, prefix: str = "", default: Any = None) -> str | None:
    """The first dotted key whose value differs between the recorded settings `old` and the
    recipe's `new`. A key the record does not have (a setting added since the checkpoint was
    trained) differs only where the recipe sets it to other than its `default`: at its default
    it does what the code did before the setting existed."""
    if isinstance(old, dict) and isinstance(new, dict):
        for key in sorted(set(old) | set(new), key=str):
            below = default.get(key) if isinstance(default, dict) else None
            if key not in old and isinstance(default, dict) and key in default and new.get(key) == below:
                continue
            found = _first_difference(old.get(key), new.get(key), f"{prefix}{key}.", below)
            if found:
                return found
        return None
    return None if old == new else prefix.rstrip(".")


def _default_settings(recipe: Recipe) -> dict[str, Any]:
    """`model_settings` with every part at its config's defaults (same plugins)."""
    out: dict[str, Any] = {}
    for kind in ("policy", *MODEL_PARTS):
        part = recipe.parts[kind]
        try:
            out[kind] = {"type": part.canonical, **type(part.config)().model_dump(mode="json")}
        except ValidationError:  # a config with required keys has no defaults to fall back on
            out[kind] = {}
    return out


def _value_at(data: Any, dotted: str) -> Any:
    for key in dotted.split("."):
        data = data.get(key) if isinstance(data, dict) else None
    return data


def check_checkpoint(checkpoint_dir: Path, recipe: Recipe, task: str) -> None:
    """Refuse, in one line, a checkpoint trained on another task or with other model settings
    than `recipe` states. A task's folder whose DONE names a shared checkpoint is checked by
    that checkpoint's record."""
    marked_in = checkpoint_dir = Path(checkpoint_dir)
    record = read_record(checkpoint_dir)
    if record is None and (checkpoint_dir / MARKER).is_file():
        checkpoint_dir = resolve_marker(checkpoint_dir)
        record = read_record(checkpoint_dir)
    _check_marker(marked_in, checkpoint_dir, record)
    if record is None:
        return  # trained before checkpoints recorded themselves: nothing to compare with
    verify_files(checkpoint_dir)
    trained_on = list(record.get("tasks") or [])
    if task not in trained_on:
        learnt = ", ".join(f"'{t}'" for t in trained_on) or "no task"
        raise FociError(
            f"checkpoint {checkpoint_dir} was trained on task {learnt}; the recipe "
            f"evaluates it on '{task}': give the checkpoint of '{task}'"
        )
    differing = _first_difference(record.get("model", {}), model_settings(recipe), default=_default_settings(recipe))
    if differing:
        ours = _value_at(model_settings(recipe), differing)
        theirs = _value_at(record.get("model", {}), differing)
        raise FociError(
            f"checkpoint {checkpoint_dir} was trained with {differing}={theirs!r}, the recipe "
            f"says {ours!r}: evaluate it with the recipe it was trained with "
            f"({Path(checkpoint_dir) / 'recipe.yaml'}), or train again"
        )


def checkpoints_in(root: Path, recipe: Recipe, skip: Collection[str] = frozenset()) -> dict[str, Path]:
    """Per-task checkpoints from a run folder, its checkpoints/ folder, one task's folder, or
    (one task) a folder the recipe's policy says holds its checkpoint (the layout is the
    policy's), each checked against the recipe (trained on that task, with its model settings)."""
    tasks = recipe.model.tasks
    out: dict[str, Path] = {}
    for task in [t for t in tasks if t not in skip]:
        for base in (root / "checkpoints" / task, root / task):
            if (base / MARKER).is_file():
                check_checkpoint(base, recipe, task)
                out[task] = resolve_marker(base)
                break
        else:
            if len(tasks) == 1 and (
                (root / MARKER).is_file() or (root / RECORD).is_file() or Parts(recipe).policy.is_checkpoint(root)
            ):
                check_checkpoint(root, recipe, task)
                out[task] = resolve_marker(root) if (root / MARKER).is_file() else root
            else:
                raise DataFileError(
                    f"{root}: no checkpoint for task '{task}' (expected {root}/checkpoints/"
                    f"{task}/DONE, {root}/{task}/DONE, or a checkpoint folder of the "
                    f"recipe's policy)"
                )
    return out
