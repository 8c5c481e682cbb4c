"""The plugin registry: loads entry points of the group `foci`, collects what their hooks
register, and builds parts by name.

Autoloading can be switched off (for tests, or to debug a broken plugin):
`FOCI_DISABLE_PLUGIN_AUTOLOAD=1` loads no entry point at all; `FOCI_PLUGINS=a,b` loads only the
entry points named a and b.
"""

from __future__ import annotations

import importlib
import inspect
import os
import re
from dataclasses import dataclass, field
from importlib import metadata
from typing import Any, Callable, Iterable, Mapping

import pluggy
from pydantic import ValidationError

from . import hookspecs
from .config import PartConfig
from .errors import PluginError, validation_problem
from .types import TaskSpec

ENTRY_POINT_GROUP = "foci"

# Recipe key -> hook suffix. The order is the order `foci plugins` lists them in.
KINDS: dict[str, str] = {
    "simulator": "simulator",
    "task": "task",
    "segmenter": "segmenter",
    "pose_estimator": "pose_estimator",
    "pointcloud_encoder": "pointcloud_encoder",
    "text_encoder": "text_encoder",
    "goal_head": "goal_head",
    "planner": "planner",
    "embodiment": "embodiment",
    "policy": "policy",
}
PART_KINDS = tuple(k for k in KINDS if k != "task")
NAME_PATTERN = re.compile(r"^[a-z0-9][a-z0-9.\-]*$")
LOCAL_DIST = "(local)"


@dataclass
class PluginSpec:
    kind: str
    name: str
    factory: Any  # a class / callable, or "module:attr"
    config_class: type[PartConfig]
    summary: str
    aliases: dict[str, dict[str, Any]]
    distribution: str
    version: str

    def load_factory(self) -> Callable[[PartConfig], Any]:
        if isinstance(self.factory, str):
            module_name, _, attr = self.factory.partition(":")
            try:
                module = importlib.import_module(module_name)
                return getattr(module, attr)
            except (ImportError, AttributeError) as exc:
                raise PluginError(
                    f"{self.kind} '{self.name}' (from {self.distribution}) cannot be loaded: {exc}"
                ) from exc
        return self.factory

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "name": self.name,
            "aliases": {a: p for a, p in self.aliases.items()},
            "distribution": self.distribution,
            "version": self.version,
            "summary": self.summary,
        }


@dataclass
class TaskEntry:
    spec: TaskSpec
    simulator: str
    distribution: str
    version: str

    def to_dict(self) -> dict[str, Any]:
        return {**self.spec.to_dict(), "simulator": self.simulator,
                "distribution": self.distribution, "version": self.version}


def _summary_of(factory: Any) -> str:
    doc = None if isinstance(factory, str) else inspect.getdoc(factory)
    return doc.strip().splitlines()[0] if doc else ""


def _normalise_aliases(aliases: Mapping[str, Mapping[str, Any]] | Iterable[str] | None) -> dict[str, dict]:
    if not aliases:
        return {}
    if isinstance(aliases, Mapping):
        return {str(k): dict(v or {}) for k, v in aliases.items()}
    return {str(a): {} for a in aliases}


@dataclass
class Registry:
    plugins: dict[str, dict[str, PluginSpec]] = field(default_factory=lambda: {k: {} for k in KINDS if k != "task"})
    tasks: dict[str, TaskEntry] = field(default_factory=dict)
    # alias -> (kind, canonical name)
    aliases: dict[str, dict[str, str]] = field(default_factory=lambda: {k: {} for k in KINDS if k != "task"})
    distributions: dict[str, str] = field(default_factory=dict)  # dist name -> version
    manager: pluggy.PluginManager | None = None

    # ------------------------------------------------------------------ registration
    def _register_part(self, kind: str, dist: str, version: str):
        def register(name: str, factory: Any, *, config: type[PartConfig] | None = None,
                     aliases: Mapping[str, Mapping[str, Any]] | Iterable[str] | None = None,
                     summary: str | None = None) -> None:
            if not isinstance(name, str) or not NAME_PATTERN.match(name):
                raise PluginError(f"{dist} registers a {kind} with an invalid name {name!r}: use "
                                  "lower-case letters, digits, '-' and '.'")
            config_class = config or PartConfig
            if not (isinstance(config_class, type) and issubclass(config_class, PartConfig)):
                raise PluginError(f"{dist}: the config of {kind} '{name}' must subclass foci_core.config.PartConfig")
            alias_map = _normalise_aliases(aliases)
            for candidate in [name, *alias_map]:
                owner = self._owner(kind, candidate)
                if owner is not None:
                    raise PluginError(
                        f"duplicate {kind} name '{candidate}': registered by {owner.distribution} "
                        f"and by {dist}; uninstall one of them or rename the part")
            for alias, preset in alias_map.items():
                unknown = set(preset) - set(config_class.model_fields)
                if unknown:
                    raise PluginError(f"{dist}: alias '{alias}' of {kind} '{name}' presets unknown "
                                      f"parameter(s) {sorted(unknown)}")
            spec = PluginSpec(kind, name, factory, config_class, summary or _summary_of(factory),
                              alias_map, dist, version)
            self.plugins[kind][name] = spec
            for alias in alias_map:
                self.aliases[kind][alias] = name
        return register

    def _register_task(self, dist: str, version: str):
        def register(spec: TaskSpec, simulator: str = "maniskill") -> None:
            if not isinstance(spec, TaskSpec):
                raise PluginError(f"{dist}: foci_register_task must register TaskSpec objects")
            if spec.name in self.tasks:
                other = self.tasks[spec.name].distribution
                raise PluginError(f"duplicate task name '{spec.name}': registered by {other} and by {dist}")
            self.tasks[spec.name] = TaskEntry(spec, simulator, dist, version)
        return register

    def _owner(self, kind: str, name: str) -> PluginSpec | None:
        if name in self.plugins[kind]:
            return self.plugins[kind][name]
        if name in self.aliases[kind]:
            return self.plugins[kind][self.aliases[kind][name]]
        return None

    def add_plugin(self, module: Any, distribution: str = LOCAL_DIST, version: str = "") -> None:
        """Call the hooks of one plugin object (a module or an instance with hookimpls)."""
        self.distributions.setdefault(distribution, version)
        for kind, suffix in KINDS.items():
            hook = getattr(module, f"foci_register_{suffix}", None)
            if hook is None:
                continue
            if kind == "task":
                hook(register=self._register_task(distribution, version))
            else:
                hook(register=self._register_part(kind, distribution, version))

    # ------------------------------------------------------------------ look-up
    def names(self, kind: str) -> list[str]:
        self._check_kind(kind)
        return sorted(self.plugins[kind])

    def all_names(self, kind: str) -> list[str]:
        """Names and aliases, as a user may type them."""
        self._check_kind(kind)
        return sorted([*self.plugins[kind], *self.aliases[kind]])

    def _check_kind(self, kind: str) -> None:
        if kind not in self.plugins:
            raise PluginError(f"unknown kind '{kind}'; kinds: {', '.join(PART_KINDS)}")

    def resolve(self, kind: str, name: str) -> tuple[PluginSpec, dict[str, Any]]:
        """The spec behind a name or alias, and the parameters the alias presets."""
        self._check_kind(kind)
        if name in self.plugins[kind]:
            return self.plugins[kind][name], {}
        if name in self.aliases[kind]:
            spec = self.plugins[kind][self.aliases[kind][name]]
            return spec, dict(spec.aliases[name])
        available = ", ".join(self.all_names(kind)) or "none installed"
        raise PluginError(f"unknown {kind} '{name}'; available: {available}")

    def config_for(self, kind: str, name: str, params: Mapping[str, Any] | None = None) -> PartConfig:
        spec, preset = self.resolve(kind, name)
        params = dict(params or {})
        try:
            return spec.config_class(**{**preset, **params})
        except ValidationError as exc:
            loc, message = validation_problem(exc, spec.config_class.model_fields, params)
            where = ".".join(str(p) for p in loc)
            if not where:  # a check across parameters
                raise PluginError(f"{kind} '{name}': {message}") from None
            if exc.errors()[0].get("type") == "extra_forbidden":
                raise PluginError(f"{kind} '{name}': unknown parameter {where}; {message.partition('; ')[2]}") from None
            raise PluginError(f"{kind} '{name}': parameter {where}: {message}") from None

    def build(self, kind: str, name: str, params: Mapping[str, Any] | PartConfig | None = None) -> Any:
        spec, _ = self.resolve(kind, name)
        config = params if isinstance(params, PartConfig) else self.config_for(kind, name, params)
        factory = spec.load_factory()
        return factory(config)

    def task(self, name: str) -> TaskEntry:
        if name not in self.tasks:
            available = ", ".join(sorted(self.tasks)) or "none installed"
            raise PluginError(f"unknown task '{name}'; available: {available}")
        return self.tasks[name]


def _selected_entry_points() -> list[metadata.EntryPoint]:
    if os.environ.get("FOCI_DISABLE_PLUGIN_AUTOLOAD", "").strip() not in ("", "0"):
        return []
    eps = list(metadata.entry_points(group=ENTRY_POINT_GROUP))
    only = os.environ.get("FOCI_PLUGINS")
    if only is not None:
        wanted = {n.strip() for n in only.split(",") if n.strip()}
        eps = [ep for ep in eps if ep.name in wanted]
    # One distribution may be seen twice (an editable install beside a build); keep the first.
    seen: set[tuple[str, str]] = set()
    unique = []
    for ep in eps:
        key = (ep.name, ep.value)
        if key not in seen:
            seen.add(key)
            unique.append(ep)
    return sorted(unique, key=lambda ep: (ep.dist.name if ep.dist else "", ep.name))


def load_registry(extra_plugins: Iterable[Any] = ()) -> Registry:
    """A fresh registry of every installed plugin (plus `extra_plugins`, for tests)."""
    registry = Registry()
    manager = pluggy.PluginManager(hookspecs.PROJECT)
    manager.add_hookspecs(hookspecs)
    registry.manager = manager
    for ep in _selected_entry_points():
        dist = ep.dist.name if ep.dist else LOCAL_DIST
        version = ep.dist.version if ep.dist else ""
        try:
            module = ep.load()
        except Exception as exc:  # a broken third-party plugin must not take Foci down silently
            raise PluginError(f"plugin '{ep.name}' from {dist} failed to import: {exc}") from exc
        manager.register(module, name=f"{dist}:{ep.name}")
        registry.add_plugin(module, dist, version)
    for module in extra_plugins:
        manager.register(module)
        registry.add_plugin(module)
    try:  # a hook name with a typo would otherwise be ignored without a word
        manager.check_pending()
    except pluggy.PluginValidationError as exc:
        raise PluginError(f"a plugin implements a hook Foci does not define: {exc}") from exc
    return registry


_CACHED: Registry | None = None


def get_registry(refresh: bool = False) -> Registry:
    """The process-wide registry, loaded on first use."""
    global _CACHED
    if _CACHED is None or refresh:
        _CACHED = load_registry()
    return _CACHED
