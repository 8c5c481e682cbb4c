"""What the `foci segment`, `foci analyze` and `foci calibrate` commands share: reading demo
files, finding each demo's task, building a segmenter from a name and `key=value` settings."""

from __future__ import annotations

from collections import OrderedDict
from pathlib import Path
from typing import Any, Sequence

import yaml
from foci_core.errors import DataFileError, EnvironmentProblem, PluginError
from foci_core.interfaces import Segmenter
from foci_core.registry import get_registry
from foci_core.types import Demo, TaskSpec


def read_demo_file(path: Path) -> list[Demo]:
    path = Path(path)
    if not path.is_file():
        raise DataFileError(f"{path}: no such demo file")
    try:
        from foci_core.demofile import read_demos
    except ImportError as exc:
        raise EnvironmentProblem(f"reading {path} needs foci_core.demofile, which cannot be imported: {exc}") from exc
    demos = list(read_demos(path))
    if not demos:
        raise DataFileError(f"{path}: the file holds no demos")
    return demos


def task_of(name: str) -> TaskSpec:
    return get_registry().task(name).spec


def group_by_task(demos: Sequence[Demo], min_demos: int = 1, why: str = "",
                  source: Path | str = "") -> list[tuple[TaskSpec, list[Demo]]]:
    """Demos grouped by task, in file order; `min_demos` per task (cross-demo statistics need
    two at least), else one DataFileError naming the task, the file and `why`."""
    groups: OrderedDict[str, list[Demo]] = OrderedDict()
    for d in demos:
        groups.setdefault(d.task, []).append(d)
    for name, ds in groups.items():
        if len(ds) < min_demos:
            raise DataFileError(f"{source or 'the demo file'} holds {len(ds)} demo(s) of task '{name}'; "
                                f"{why or 'this'} needs at least {min_demos} per task")
    return [(task_of(name), ds) for name, ds in groups.items()]


def parse_settings(settings: Sequence[str]) -> dict[str, Any]:
    """`key=value` strings (values read as YAML scalars: 0.4, true, pelt) into a dict."""
    out: dict[str, Any] = {}
    for item in settings:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise PluginError(f"--set {item!r}: expected key=value, e.g. --set penalty=0.4")
        out[key.strip()] = yaml.safe_load(value)
    return out


def build_segmenter(name: str, settings: Sequence[str] = ()) -> Segmenter:
    return get_registry().build("segmenter", name, parse_settings(settings))


def segmenter_params(segmenter: Segmenter) -> dict[str, Any]:
    return segmenter.config.model_dump()
