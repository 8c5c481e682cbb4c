"""Demo files compared by content: a digest over what a demo records (recording-only fields left out), and
the items where two files differ (`foci demos compare`)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np

from foci_core.data.demofile import _h5py, _json_safe, _problem
from foci_core.errors import DataFileError

# What a demo records about its recording, not about the demonstration: left out of its digest
# (the robot description names files by this machine's paths)
RECORDING_ONLY = ("seconds", "robot_description")


def content_digest(path: str | Path) -> str:
    """A short digest of what a demo file holds: every dataset and attribute, in a fixed order,
    less the recording's wall time. Demos recorded again from the same seeds digest the same,
    where the file's bytes (its recording time among them) would not."""
    digest = hashlib.sha256()
    for name, value in sorted(_file_items(path).items()):
        digest.update(name.encode())
        if isinstance(value, np.ndarray) and value.dtype.kind != "O":  # objects: their text, not pointers
            digest.update(f"{value.dtype.str}{value.shape}".encode())
            digest.update(np.ascontiguousarray(value).tobytes())
        elif isinstance(value, np.ndarray):
            digest.update(repr(value.tolist()).encode())
        else:
            digest.update(json.dumps(_json_safe(value), sort_keys=True).encode())
    return digest.hexdigest()[:16]


def _file_items(path: str | Path) -> dict[str, Any]:
    """Every dataset (name -> array) and attribute (name@key -> value) of an HDF5 file; a demo's
    meta is split into its keys (name@meta.key), less the recording-only ones."""
    h5py = _h5py()
    if not Path(path).is_file():
        raise DataFileError(f"{path}: no such demo file")
    out: dict[str, Any] = {}

    def add(name: str, item) -> None:
        for key, value in item.attrs.items():
            if key == "meta":
                try:
                    meta = json.loads(value)
                except (TypeError, ValueError) as exc:
                    raise DataFileError(
                        f"{path}: {name}: attribute 'meta' is not JSON ({type(exc).__name__}), "
                        "expected a JSON object; the file is damaged"
                    ) from None
                if not isinstance(meta, dict):
                    raise DataFileError(
                        f"{path}: {name}: attribute 'meta' is a JSON {type(meta).__name__}, "
                        "expected an object; the file is damaged"
                    )
                for k, v in meta.items():
                    if k not in RECORDING_ONLY:
                        out[f"{name}@meta.{k}"] = v
            else:
                out[f"{name}@{key}"] = np.asarray(value).tolist()
        if isinstance(item, h5py.Dataset):
            out[name] = np.asarray(item[()])

    try:
        with h5py.File(path, "r") as f:
            add("/", f)
            f.visititems(add)
    except OSError as exc:
        raise DataFileError(f"{path}: not a readable demo file ({_problem(exc)})") from None
    return out


def compare_files(a: str | Path, b: str | Path) -> list[dict[str, Any]]:
    """What differs between two demo files, item by item (datasets, attributes, meta keys; the
    recording's wall time left out): an empty list when they hold the same demonstrations."""
    left, right = _file_items(a), _file_items(b)
    rows = []
    for name in sorted(set(left) | set(right)):
        if name not in left or name not in right:
            rows.append({"item": name, "difference": f"only in the {'first' if name in left else 'second'} file"})
            continue
        x, y = left[name], right[name]
        if isinstance(x, np.ndarray) and isinstance(y, np.ndarray):
            if x.shape != y.shape or x.dtype != y.dtype:
                rows.append({"item": name, "difference": f"{x.dtype}{list(x.shape)} against {y.dtype}{list(y.shape)}"})
            elif not np.array_equal(x, y, equal_nan=x.dtype.kind in "fc"):
                if x.dtype.kind in "fciu":
                    gap = float(np.nanmax(np.abs(x.astype(np.float64) - y.astype(np.float64))))
                    rows.append({"item": name, "difference": f"values differ by up to {gap:.3g}"})
                else:
                    rows.append({"item": name, "difference": "values differ"})
        elif json.dumps(_json_safe(x), sort_keys=True) != json.dumps(_json_safe(y), sort_keys=True):
            rows.append({"item": name, "difference": f"{str(x)[:60]} against {str(y)[:60]}"})
    return rows
