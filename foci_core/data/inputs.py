"""What commands share when they read a user's input, whichever plugin adds the command: a demo
file, the tasks of its demos, `key=value` settings, and a part built from a name and settings.
Each mistake raises a `FociError` naming the file, option or value."""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from foci_core.data.demofile import read_demos
from foci_core.errors import DataFileError, PluginError
from foci_core.plugins.registry import Registry, get_registry
from foci_core.recipes.recipe_files import safe_load_bounded
from foci_core.types import Demo, TaskSpec


def read_demo_file(path: Path) -> list[Demo]:
    """Every demo of a demo file (as `foci demos collect` writes them); at least one."""

    path = Path(path)
    if not path.is_file():
        raise DataFileError(f"{path}: no such demo file")
    demos = list(read_demos(path))
    if not demos:
        raise DataFileError(f"{path}: the file holds no demos")
    return demos


def task_of(name: str, registry: Registry | None = None) -> TaskSpec:
    return (registry or get_registry()).task(name).spec


def group_by_task(
    demos: Sequence[Demo], min_demos: int = 1, why: str = "", source: Path | str = "", registry: Registry | None = None
) -> list[tuple[TaskSpec, list[Demo]]]:
    """The demos grouped by task, in the order the tasks first appear; `min_demos` per task
    (cross-demo statistics need two at least), else one DataFileError naming the task, the file
    and `why`."""
    groups: OrderedDict[str, list[Demo]] = OrderedDict()
    for d in demos:
        groups.setdefault(d.task, []).append(d)
    for name, ds in groups.items():
        if len(ds) < min_demos:
            raise DataFileError(
                f"{source or 'the demo file'} holds {len(ds)} demo(s) of task '{name}'; "
                f"{why or 'this'} needs at least {min_demos} per task"
            )
    return [(task_of(name, registry), ds) for name, ds in groups.items()]


def parse_settings(settings: Sequence[str], option: str = "--set") -> dict[str, Any]:
    """`key=value` strings (values read as YAML scalars: 0.4, true, pelt) into a dict."""
    out: dict[str, Any] = {}
    for item in settings:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise PluginError(f"{option} {item!r}: expected key=value, e.g. {option} penalty=0.4")
        try:
            out[key.strip()] = safe_load_bounded(value)
        except yaml.YAMLError:
            raise PluginError(f"{option} {item!r}: the value is not a YAML scalar") from None
    return out


def build_part(kind: str, name: str, settings: Sequence[str] = (), registry: Registry | None = None) -> Any:
    """The part `name` of `kind` with `key=value` settings (as `--set` options give them)."""
    return (registry or get_registry()).build(kind, name, parse_settings(settings))
