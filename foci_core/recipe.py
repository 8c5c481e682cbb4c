"""Recipes: YAML files that pick a plugin by name for each part, with its parameters.

    name: quickstart
    seed: 0
    tasks: [stack-cube]
    segmenter: {type: pelt, penalty: 0.6}   # or the short form `segmenter: fixed20`
    ...

Loading validates everything up front: the sections' keys, each part's plugin name (against the
registry) and its parameters (against the plugin's config class). A mistake raises `RecipeError`
with one line `FILE:LINE: yaml.path: what is wrong; what is accepted`.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from .config import PartConfig
from .errors import PluginError, RecipeError
from .registry import PART_KINDS, Registry, get_registry

# The plugin each part uses when a recipe leaves it out (the paper's choices where they exist).
DEFAULT_PARTS: dict[str, str] = {
    "simulator": "maniskill",
    "segmenter": "pelt",
    "pose_estimator": "gt",
    "pointcloud_encoder": "pointnet2",
    "text_encoder": "hash",
    "goal_head": "gmm",
    "planner": "fcl-rrt",
    "embodiment": "panda",
    "policy": "foci",
}


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid")


class DemosSection(_Section):
    """How the demonstrations are collected."""

    count: int = Field(1, ge=1, description="demonstrations per task (the method needs one)")
    seed: int = Field(0, ge=0, description="seed of the first demo; demo k uses seed + k")
    keep_failures: bool = False
    max_attempts: int = Field(20, ge=1, description="expert attempts per kept demo before giving up")


class EvaluationSection(_Section):
    """How the trained policy is evaluated."""

    episodes: int = Field(25, ge=1, description="unseen episodes per run")
    runs: int = Field(3, ge=1, description="independent runs (different seeds) for mean and std")
    seed: int = Field(10_000, ge=0, description="first episode seed; disjoint from the demo seeds")
    plot_episodes: list[int] = Field(default_factory=list,
                                     description="episode indices whose predicted and executed TCP paths are plotted")


class RecipeModel(_Section):
    name: str = "recipe"
    seed: int = 0
    tasks: list[str] = Field(default_factory=lambda: ["stack-cube"], min_length=1)
    demos: DemosSection = Field(default_factory=DemosSection)
    evaluation: EvaluationSection = Field(default_factory=EvaluationSection)


SECTION_KEYS = set(RecipeModel.model_fields)
TOP_LEVEL_KEYS = SECTION_KEYS | set(PART_KINDS)


@dataclass
class PartChoice:
    kind: str
    name: str  # as written (may be an alias)
    canonical: str
    config: PartConfig
    distribution: str
    version: str

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.name, **self.config.model_dump(mode="json")}


@dataclass
class Recipe:
    """A validated recipe: its sections and one validated config per part."""

    model: RecipeModel
    parts: dict[str, PartChoice]
    source: str  # file path, or "<template>"
    overrides: list[str] = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.model.name

    def resolved(self) -> dict[str, Any]:
        """Everything, defaults filled in: what a run folder records."""
        data = self.model.model_dump(mode="json")
        for kind in PART_KINDS:
            data[kind] = self.parts[kind].to_dict()
        return data

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.resolved(), sort_keys=False)

    def plugin_versions(self) -> dict[str, dict[str, str]]:
        return {k: {"name": p.canonical, "distribution": p.distribution, "version": p.version}
                for k, p in self.parts.items()}


# ---------------------------------------------------------------------------- YAML positions

def _line_of(root: yaml.Node | None, path: Iterable[Any]) -> int | None:
    """1-based line of the node at `path` (keys / indices), or of its deepest existing parent."""
    node = root
    line = node.start_mark.line + 1 if node is not None else None
    for key in path:
        if isinstance(node, yaml.MappingNode):
            for k_node, v_node in node.value:
                if k_node.value == str(key):
                    node, line = v_node, k_node.start_mark.line + 1
                    break
            else:
                return line
        elif isinstance(node, yaml.SequenceNode) and isinstance(key, int) and key < len(node.value):
            node = node.value[key]
            line = node.start_mark.line + 1
        else:
            return line
    return line


def _dotted(path: Iterable[Any]) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out or "(top level)"


class _Locator:
    def __init__(self, source: str, root: yaml.Node | None, overridden: set[tuple[str, ...]]):
        self.source, self.root, self.overridden = source, root, overridden

    def error(self, path: list[Any], message: str) -> RecipeError:
        key = tuple(str(p) for p in path)
        if any(key[: len(o)] == o for o in self.overridden):
            where = f"{self.source} (--set)"
        else:
            line = _line_of(self.root, path)
            where = f"{self.source}:{line}" if line else self.source
        return RecipeError(f"{where}: {_dotted(path)}: {message}")


def _pydantic_message(err: Mapping[str, Any]) -> str:
    kind = err.get("type", "")
    if kind == "extra_forbidden":
        return "unknown key"
    msg = err.get("msg", "invalid value")
    if "input" in err and kind not in ("missing",):
        return f"{msg} (got {err['input']!r})"
    return msg


# ---------------------------------------------------------------------------- overrides

def parse_override(text: str) -> tuple[list[str], Any]:
    """'a.b=value' -> (['a', 'b'], value parsed as a YAML scalar)."""
    if "=" not in text:
        raise RecipeError(f"--set {text!r}: expected KEY.PATH=VALUE, e.g. --set segmenter.penalty=0.4")
    key, _, raw = text.partition("=")
    path = [p for p in key.strip().split(".") if p]
    if not path:
        raise RecipeError(f"--set {text!r}: the key is empty")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    return path, value


def apply_override(data: dict[str, Any], path: list[str], value: Any) -> None:
    node = data
    for i, key in enumerate(path[:-1]):
        child = node.get(key)
        if child is None:
            child = node[key] = {}
        elif isinstance(child, str) and i == 0 and key in PART_KINDS:
            child = node[key] = {"type": child}  # short form `segmenter: pelt`
        elif not isinstance(child, dict):
            raise RecipeError(f"--set {'.'.join(path)}: '{'.'.join(path[: i + 1])}' is not a mapping")
        node = child
    node[path[-1]] = value


# ---------------------------------------------------------------------------- loading

def _read(path: Path) -> tuple[dict[str, Any], yaml.Node | None]:
    if not path.is_file():
        raise RecipeError(f"{path}: no such recipe file")
    text = path.read_text()
    try:
        root = yaml.compose(text)
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f":{mark.line + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise RecipeError(f"{path}{line}: not valid YAML: {problem}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise RecipeError(f"{path}:1: a recipe must be a mapping of sections, got {type(data).__name__}")
    return data, root


def load_recipe(path: str | Path, overrides: Iterable[str] = (), registry: Registry | None = None,
                replace_parts: Mapping[str, str] | None = None) -> Recipe:
    """Read, override and validate a recipe file.

    `overrides` are `--set a.b=value` strings; `replace_parts` swaps a part's plugin
    (`{"segmenter": "fixed20"}`, as `foci ablate` does), dropping the old plugin's parameters.
    """
    path = Path(path)
    data, root = _read(path)
    return build_recipe(data, str(path), root, overrides, registry, replace_parts)


def build_recipe(data: Mapping[str, Any], source: str, root: yaml.Node | None = None,
                 overrides: Iterable[str] = (), registry: Registry | None = None,
                 replace_parts: Mapping[str, str] | None = None) -> Recipe:
    registry = registry or get_registry()
    data = copy.deepcopy(dict(data))
    overridden: set[tuple[str, ...]] = set()
    overrides = list(overrides)
    for text in overrides:
        keys, value = parse_override(text)
        apply_override(data, keys, value)
        overridden.add(tuple(keys))
    for kind, name in (replace_parts or {}).items():
        data[kind] = {"type": name}
        overridden.add((kind,))
    where = _Locator(source, root, overridden)

    for key in data:
        if key not in TOP_LEVEL_KEYS:
            accepted = ", ".join(sorted(TOP_LEVEL_KEYS))
            raise where.error([key], f"unknown section; accepted: {accepted}")

    sections = {k: v for k, v in data.items() if k in SECTION_KEYS}
    try:
        model = RecipeModel(**sections)
    except ValidationError as exc:
        err = exc.errors()[0]
        raise where.error(list(err["loc"]), _pydantic_message(err)) from None

    def check_tasks() -> None:
        for i, task in enumerate(model.tasks):
            if task not in registry.tasks:
                available = ", ".join(sorted(registry.tasks)) or "none installed"
                raise where.error(["tasks", i], f"unknown task '{task}'; available: {available}")

    # Check in the order the file is written, so the first mistake in it is the one reported.
    written = [k for k in data if k in PART_KINDS or k == "tasks"]
    order = written + [k for k in PART_KINDS if k not in written] + (["tasks"] if "tasks" not in written else [])
    parts: dict[str, PartChoice] = {}
    for kind in order:
        if kind == "tasks":
            check_tasks()
            continue
        raw = data.get(kind, DEFAULT_PARTS[kind])
        if isinstance(raw, str):
            raw = {"type": raw}
        if not isinstance(raw, dict):
            raise where.error([kind], f"expected a plugin name or a mapping with 'type', got {raw!r}")
        params = dict(raw)
        name = params.pop("type", None)
        if name is None:
            name = DEFAULT_PARTS[kind]
        if not isinstance(name, str):
            raise where.error([kind, "type"], f"expected a plugin name, got {name!r}")
        try:
            spec, preset = registry.resolve(kind, name)
        except PluginError as exc:
            if kind not in data:
                available = ", ".join(registry.all_names(kind)) or "none installed"
                raise where.error([kind], f"not given, and the default {kind} '{name}' is not "
                                          f"installed; available: {available}") from None
            raise where.error([kind, "type"], str(exc)) from None
        try:
            config = spec.config_class(**{**preset, **params})
        except ValidationError as exc:
            err = exc.errors()[0]
            loc = list(err["loc"])
            message = _pydantic_message(err)
            if err.get("type") == "extra_forbidden":
                fields = ", ".join(sorted(spec.config_class.model_fields)) or "none"
                message = f"unknown key for {kind} '{name}'; accepted: {fields}"
            raise where.error([kind, *loc], message) from None
        parts[kind] = PartChoice(kind, name, spec.name, config, spec.distribution, spec.version)
    parts = {k: parts[k] for k in PART_KINDS}
    return Recipe(model, parts, source, overrides)


def template(registry: Registry | None = None) -> dict[str, Any]:
    """A full recipe with every default, generated from the registry so it cannot drift."""
    registry = registry or get_registry()
    data: dict[str, Any] = RecipeModel().model_dump(mode="json")
    if data["tasks"][0] not in registry.tasks and registry.tasks:
        data["tasks"] = [sorted(registry.tasks)[0]]
    for kind in PART_KINDS:
        name = DEFAULT_PARTS[kind]
        if name not in registry.plugins[kind] and registry.plugins[kind]:
            name = registry.names(kind)[0]
        if name in registry.plugins[kind]:
            spec = registry.plugins[kind][name]
            data[kind] = {"type": name, **spec.config_class().model_dump(mode="json")}
        else:
            data[kind] = {"type": name}
    return data
