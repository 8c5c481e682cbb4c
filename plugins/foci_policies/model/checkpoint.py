"""Checkpoint files: what they hold, how they are written atomically and read back with checks.

A checkpoint is a torch file of plain data (loads with `weights_only=True`): the format tag and
version, library versions, the model config with each part's resolved name and parameters, the
training config, normalisation statistics, cached text embeddings, weights, the loss history,
and (for resumable snapshots) optimiser, schedule and random-generator states.
"""

from __future__ import annotations

import os
import platform
from pathlib import Path
from typing import Any

import torch

from foci_core.errors import DataFileError

FORMAT = "foci-interaction-model"
FORMAT_VERSION = 1
FINAL_NAME = "model.pt"
SNAPSHOT_NAME = "last.pt"


def versions() -> dict[str, str]:
    from foci_core import __version__

    return {"foci": __version__, "torch": str(torch.__version__), "python": platform.python_version()}


def save(data: dict[str, Any], path: Path) -> Path:
    """Write to a temporary file first, so an interrupted save never leaves half a checkpoint."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save({"format": FORMAT, "format_version": FORMAT_VERSION, "versions": versions(), **data}, tmp)
    os.replace(tmp, path)
    return path


def read(path: Path) -> dict[str, Any]:
    path = Path(path)
    if path.is_dir():
        path = path / FINAL_NAME
    if not path.is_file():
        raise DataFileError(f"checkpoint {path} does not exist")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for a file that is not a torch file
        first_line = (str(exc).strip().splitlines() or [""])[0]
        raise DataFileError(f"checkpoint {path} cannot be read: {type(exc).__name__}: {first_line}") from exc
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise DataFileError(f"{path} is not a Foci interaction-model checkpoint")
    if data.get("format_version") != FORMAT_VERSION:
        raise DataFileError(
            f"checkpoint {path} has format version {data.get('format_version')}; "
            f"this Foci reads version {FORMAT_VERSION}"
        )
    data["path"] = str(path)
    return data
