"""policy.json, the Foci policy's manifest: which model file is the GOI model and which the OOI
model (paths inside the checkpoint folder), the content digest of each, and the pushes the
demos showed.

It is read with checks before any model loads, so a manifest edited by hand, copied from another
checkpoint, or naming another run's models or the wrong kind's is refused in one line that names
the file, even in a policy folder without the pipeline's `checkpoint.json` to verify it by.
Manifests written before they carried digests load as before, checked for everything else.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from foci_core.errors import DataFileError
from foci_core.files import file_sha256, write_json_atomic
from foci_core.types import InteractionKind

MANIFEST = "policy.json"
MODELS, DIGESTS, PUSH_GOALS = "models", "model_digests", "push_goals"
KINDS = tuple(k.value for k in InteractionKind)


def write_manifest(out_dir: Path, content: Mapping[str, Any], models: Mapping[str, Path]) -> Path:
    """policy.json for the models trained into `out_dir` (kind -> path of its model file)."""
    out_dir = Path(out_dir)
    relative = {kind: Path(path).resolve().relative_to(out_dir.resolve()).as_posix() for kind, path in models.items()}
    digests = {kind: file_sha256(out_dir / rel) for kind, rel in relative.items()}
    return write_json_atomic(out_dir / MANIFEST, {**content, MODELS: relative, DIGESTS: digests})


def _refuse(path: Path, what: str) -> DataFileError:
    return DataFileError(f"{path}: {what}; the Foci policy's manifest is damaged: restore it, or train again")


def _model_paths(folder: Path, path: Path, manifest: dict[str, Any]) -> dict[str, Path]:
    models = manifest.get(MODELS)
    if not isinstance(models, dict) or not models:
        raise _refuse(
            path, f"'{MODELS}' is {type(models).__name__}, expected a mapping of {' or '.join(KINDS)} to a file"
        )
    out: dict[str, Path] = {}
    inside = folder.resolve()
    for kind, rel in models.items():
        if kind not in KINDS:
            raise _refuse(path, f"'{MODELS}' names a model of kind '{kind}'; the kinds are {', '.join(KINDS)}")
        if not isinstance(rel, str) or not rel or Path(rel).is_absolute():
            raise _refuse(path, f"'{MODELS}.{kind}' is {rel!r}, expected a path relative to {folder}")
        model = folder / rel
        if inside not in model.resolve().parents:
            raise _refuse(path, f"'{MODELS}.{kind}' names {rel}, outside the checkpoint's own folder {folder}")
        if not model.is_file():
            raise DataFileError(f"{path}: the {kind} model {rel} is missing: restore it, or train again")
        out[kind] = model
    return out


def _check_digests(path: Path, manifest: dict[str, Any], models: dict[str, Path]) -> None:
    digests = manifest.get(DIGESTS)
    if digests is None:
        return  # written before manifests carried digests
    if not isinstance(digests, dict) or set(digests) != set(models):
        raise _refuse(path, f"'{DIGESTS}' does not give one digest for each model of '{MODELS}'")
    for kind, model in sorted(models.items()):
        now = file_sha256(model)
        if now != digests[kind]:
            twin = next((k for k, d in digests.items() if d == now and k != kind), None)
            how = f"it holds the {twin} model" if twin else "its content differs"
            raise DataFileError(
                f"{path}: the {kind} model {model.relative_to(path.parent).as_posix()} is not the one "
                f"trained with this manifest ({how}; content digest {now[:12]}, recorded "
                f"{str(digests[kind])[:12]}): restore it, or train again"
            )


def _check_push_goals(path: Path, manifest: dict[str, Any]) -> None:
    goals = manifest.get(PUSH_GOALS, {})
    shape = "a mapping of task to {subtask index: {direction: [x, y, z], reach: metres}}"
    if not isinstance(goals, dict) or not all(isinstance(g, dict) for g in goals.values()):
        raise _refuse(path, f"'{PUSH_GOALS}' is not {shape}")
    for task, by_subtask in goals.items():
        for index, goal in by_subtask.items():
            where = f"'{PUSH_GOALS}.{task}.{index}'"
            if not str(index).isdigit() or not isinstance(goal, dict):
                raise _refuse(path, f"{where} is not {shape}")
            direction, reach = goal.get("direction"), goal.get("reach")
            numbers = isinstance(direction, list) and len(direction) == 3
            numbers = numbers and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in direction)
            if not numbers or not isinstance(reach, (int, float)) or isinstance(reach, bool):
                raise _refuse(path, f"{where} is {goal!r}, expected {{direction: [x, y, z], reach: metres}}")


def read_manifest(folder: Path) -> tuple[dict[str, Any], dict[str, Path]]:
    """The manifest of the checkpoint in `folder`, checked, and its model files by kind."""
    folder = Path(folder)
    path = folder / MANIFEST
    if not path.is_file():
        raise DataFileError(f"{folder}: not a Foci policy checkpoint (no {MANIFEST})")
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise _refuse(path, f"not readable JSON ({type(exc).__name__})") from None
    if not isinstance(manifest, dict):
        raise _refuse(path, f"a JSON {type(manifest).__name__}, expected an object")
    models = _model_paths(folder, path, manifest)
    _check_digests(path, manifest, models)
    _check_push_goals(path, manifest)
    return manifest, models


def check_kind(path: Path, kind: str, model: Path, holds: str) -> None:
    """A model file listed under `kind` must hold a model of that kind (the GOI and OOI files of
    a manifest without digests swapped, say)."""
    if holds != kind:
        raise DataFileError(
            f"{path}: '{MODELS}.{kind}' names {model.name} in {model.parent}, which holds the {holds} model: "
            "restore the manifest, or train again"
        )
