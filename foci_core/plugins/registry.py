"""The plugin registry: loads the entry points of the group `foci` into a pluggy plugin manager,
calls their hooks through it, collects what they register, and builds parts by name.

Which plugins load (read once, when the registry loads):

- `FOCI_DISABLE_PLUGIN_AUTOLOAD=1`: no entry point at all (tests register their own).
- `FOCI_PLUGINS=a,b`: only the entry points named a and b; `FOCI_PLUGINS=no:a` every one but a
  (both can be mixed). Skipped plugins are blocked in pluggy, so they are never imported.
- `FOCI_TRACE_PLUGINS=1`: every hook call, and which plugins answer it, is written to stderr.

A plugin that fails to import, implements a hook Foci does not define, or raises in one of its
hooks is set aside as broken (`Registry.broken`), and the others still load; `foci plugins`
names it. A part that raises or returns the wrong type is reported as its plugin's fault
(`PluginFault`), naming the part and its distribution.
"""

from __future__ import annotations

import inspect
import os
import re
import sys
import weakref
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import pluggy
from pydantic import ValidationError

from foci_core.errors import FociError, PluginError, PluginFault, validation_problem
from foci_core.parts import interfaces
from foci_core.parts.config import PartConfig
from foci_core.plugins import hookspecs
from foci_core.plugins.blame import blame_of
from foci_core.plugins.entries import LOCAL_DIST, PluginInfo, PluginSpec, TaskEntry, _normalise_aliases, _summary_of
from foci_core.plugins.selection import PluginSelection, _entry_points
from foci_core.types import GROUNDING_DIFFICULTIES, TaskSpec

# Recipe key -> hook suffix. The order is the order `foci plugins` lists them in.
KINDS: dict[str, str] = {
    "simulator": "simulator",
    "task": "task",
    "grounding": "grounding",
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
# What a built part of each kind must be: the protocol (with its declared defaults) in interfaces.
INTERFACES: dict[str, type] = {
    "simulator": interfaces.Simulator,
    "grounding": interfaces.Grounding,
    "segmenter": interfaces.Segmenter,
    "pose_estimator": interfaces.PoseEstimator,
    "pointcloud_encoder": interfaces.PointCloudEncoder,
    "text_encoder": interfaces.TextEncoder,
    "goal_head": interfaces.GoalHead,
    "planner": interfaces.MotionPlanner,
    "embodiment": interfaces.Embodiment,
    "policy": interfaces.Policy,
}
NAME_PATTERN = re.compile(r"^[a-z0-9][a-z0-9.\-]*$")
DEBUG_HINT = "--debug or FOCI_DEBUG=1 shows the traceback"


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


class _PluginManager(pluggy.PluginManager):
    """pluggy's manager; like pytest's, it also takes an unmarked function named `foci_*` as a
    hook implementation, so that a hook without `@hookimpl` is not silently ignored (and a
    misspelt name is reported by `check_pending`)."""

    def parse_hookimpl_opts(self, plugin: Any, name: str):
        opts = super().parse_hookimpl_opts(plugin, name)
        if opts is None and name.startswith("foci_") and inspect.isroutine(getattr(plugin, name, None)):
            opts = {}  # type: ignore[assignment]  # pluggy fills in the defaults of an empty set
        return opts


def _new_manager() -> pluggy.PluginManager:
    manager = _PluginManager(hookspecs.PROJECT)
    manager.add_hookspecs(hookspecs)
    if os.environ.get("FOCI_TRACE_PLUGINS", "").strip() not in ("", "0"):

        def before(hook_name, impls, kwargs):
            answering = ", ".join(impl.plugin_name for impl in reversed(impls)) or "no plugin"
            sys.stderr.write(f"[foci plugins] {hook_name}({', '.join(kwargs)}) -> {answering}\n")

        def after(outcome, hook_name, impls, kwargs):
            if outcome.exception is not None:
                sys.stderr.write(f"[foci plugins] {hook_name} raised {_one_line(outcome.exception)}\n")

        manager.add_hookcall_monitoring(before, after)
    return manager


@dataclass
class Registry:
    plugins: dict[str, dict[str, PluginSpec]] = field(default_factory=lambda: {k: {} for k in PART_KINDS})
    tasks: dict[str, TaskEntry] = field(default_factory=dict)
    # alias -> canonical name, per kind
    aliases: dict[str, dict[str, str]] = field(default_factory=lambda: {k: {} for k in PART_KINDS})
    distributions: dict[str, str] = field(default_factory=dict)  # dist name -> version, of loaded plugins
    sources: dict[str, PluginInfo] = field(default_factory=dict)  # plugin name -> info (every status)
    manager: pluggy.PluginManager = field(default_factory=_new_manager)
    entry_point_names: set[str] = field(default_factory=set)  # every installed plugin's name
    unknown_selected: list[str] = field(default_factory=list)  # names in FOCI_PLUGINS no plugin has
    _built: dict[int, tuple[Any, PluginSpec]] = field(default_factory=dict, repr=False)

    # ------------------------------------------------------------------ plugins
    @property
    def broken(self) -> list[PluginInfo]:
        return [i for i in self.sources.values() if i.status == "broken"]

    @property
    def blocked(self) -> list[PluginInfo]:
        return [i for i in self.sources.values() if i.status == "blocked"]

    @property
    def installed_only(self) -> bool:
        """Whether a new process that loads the installed plugins gets this registry's parts: no
        plugin was added in this process only (`load_registry(extra_plugins=...)`, as tests do)."""
        return all(name in self.entry_point_names for name, i in self.sources.items() if i.status == "loaded")

    def add_plugin(
        self, module: Any, distribution: str = LOCAL_DIST, version: str = "", name: str | None = None
    ) -> PluginInfo:
        """Register one plugin object (a module, or an object with hook implementations) and call
        its registration hooks. A mistake raises: use this for plugins you control (tests)."""
        if inspect.ismodule(module):
            module_name = module.__name__
        else:
            module_name = module.__module__ if inspect.isclass(module) else type(module).__module__
        if name is None:  # a module registered directly: its name, numbered if taken
            name, n = module_name, 1
            while name in self.sources:
                n += 1
                name = f"{module_name}#{n}"
        info = PluginInfo(name, distribution, version, module_name)
        if info.name in self.sources and self.sources[info.name].status == "loaded":
            raise PluginError(
                f"two plugins are named '{info.name}': {self.sources[info.name].distribution} "
                f"and {distribution}; uninstall one, or skip one with FOCI_PLUGINS=no:{info.name}"
            )
        try:
            self.manager.register(module, name=info.name)
            self.manager.check_pending()  # a misspelt hook would otherwise be ignored without a word
        except pluggy.PluginValidationError as exc:
            self.manager.unregister(module)
            raise PluginError(f"{info.source} implements a hook Foci does not define: {exc}") from None
        except ValueError as exc:  # pluggy: the same object registered twice
            raise PluginError(f"{info.source} cannot be registered: {exc}") from None
        self.sources[info.name] = info
        implemented = {caller.name for caller in self.manager.get_hookcallers(module) or []}
        try:
            for kind, suffix in KINDS.items():
                hook = f"foci_register_{suffix}"
                if hook not in implemented:
                    continue
                register = self._register_task(info) if kind == "task" else self._register_part(kind, info)
                try:
                    self._call_one(info.name, hook, register=register)
                except FociError:
                    raise
                except Exception as exc:  # noqa: BLE001 (the plugin's bug, said to be so)
                    raise PluginFault(f"{info.source} failed in {hook}: {_one_line(exc)}") from exc
        except Exception:
            self._drop(info.name)
            raise
        self.distributions.setdefault(distribution, version)
        return info

    def _load_isolated(self, module: Any, info: PluginInfo) -> None:
        """add_plugin, but a failure sets the plugin aside as broken instead of raising."""
        try:
            self.add_plugin(module, info.distribution, info.version, name=info.name)
        except SystemExit as exc:  # sys.exit in a hook: named, not a silent end of every command
            self.set_aside(info, f"{info.source} called sys.exit({exc.code!r}) while registering", exc)
        except Exception as exc:  # any failure of a third-party plugin must not take Foci down
            message = str(exc) if isinstance(exc, FociError) else f"{info.source} failed to register: {_one_line(exc)}"
            self.set_aside(info, message, exc)

    def _drop(self, plugin: str) -> None:
        """Forget everything `plugin` registered (it broke halfway)."""
        for kind in PART_KINDS:
            for name in [n for n, s in self.plugins[kind].items() if s.plugin == plugin]:
                del self.plugins[kind][name]
            for alias in [a for a, n in self.aliases[kind].items() if n not in self.plugins[kind]]:
                del self.aliases[kind][alias]
        for name in [n for n, t in self.tasks.items() if t.plugin == plugin]:
            del self.tasks[name]
        if self.manager.has_plugin(plugin):
            self.manager.unregister(name=plugin)
        self.sources.pop(plugin, None)

    def _call_one(self, plugin: str, hook_name: str, **kwargs: Any) -> list[Any]:
        """Call one plugin's implementation of a hook, through pluggy."""
        others = [p for p in self.manager.get_plugins() if self.manager.get_name(p) != plugin]
        return self.manager.subset_hook_caller(hook_name, remove_plugins=others)(**kwargs)

    def implementing(self, hook_name: str) -> list[PluginInfo]:
        """The loaded plugins that implement `hook_name`, first-registered first: the reverse of
        pluggy's call order, as pytest lists its report headers (`tryfirst`/`trylast` move a
        plugin as pluggy does)."""
        out = []
        for impl in getattr(self.manager.hook, hook_name).get_hookimpls():
            info = self.sources.get(impl.plugin_name)
            out.append(info or PluginInfo(impl.plugin_name, LOCAL_DIST, "", impl.plugin_name))
        return out

    def call_plugin(self, info: PluginInfo, hook_name: str, **kwargs: Any) -> tuple[bool, list[Any]]:
        """(True, results) of one plugin's implementation of a hook; (False, []) when it raised:
        the plugin is then set aside as broken, with the error, and the caller goes on."""
        try:
            return True, self._call_one(info.name, hook_name, **kwargs)
        except FociError as exc:
            self.set_aside(info, str(exc), exc)
        except SystemExit as exc:  # sys.exit in a hook: named, not a silent end of the command
            self.set_aside(info, f"{info.source} called sys.exit({exc.code!r}) in {hook_name}", exc)
        except Exception as exc:  # noqa: BLE001 (a plugin's bug, reported as such)
            self.set_aside(info, f"{info.source} failed in {hook_name}: {_one_line(exc)}", exc)
        return False, []

    def call_each(self, hook_name: str, **kwargs: Any) -> list[tuple[PluginInfo, Any]]:
        """(plugin, result) of every plugin implementing `hook_name` (see `implementing`); a
        plugin whose implementation raises is set aside, the others still answer."""
        out: list[tuple[PluginInfo, Any]] = []
        for info in self.implementing(hook_name):
            _, results = self.call_plugin(info, hook_name, **kwargs)
            out.extend((info, result) for result in results)
        return out

    def set_aside(self, info: PluginInfo, message: str, exc: BaseException | None = None) -> None:
        """Mark a plugin broken: what it registered is forgotten, `foci plugins` names it."""
        if info.status == "loaded":
            self._drop(info.name)
        info.status, info.error, info.exception = "broken", message, exc
        self.sources[info.name] = info

    # ------------------------------------------------------------------ registration
    def _register_part(self, kind: str, info: PluginInfo):
        dist, version = info.distribution, info.version

        def register(
            name: str,
            factory: Any,
            *,
            config: type[PartConfig] | None = None,
            aliases: Mapping[str, Mapping[str, Any]] | Iterable[str] | None = None,
            summary: str | None = None,
        ) -> None:
            if not isinstance(name, str) or not NAME_PATTERN.match(name):
                raise PluginError(
                    f"{dist} registers a {kind} with an invalid name {name!r}: use "
                    "lower-case letters, digits, '-' and '.'"
                )
            config_class = config or getattr(factory, "config_class", None) or PartConfig
            if not (isinstance(config_class, type) and issubclass(config_class, PartConfig)):
                raise PluginError(
                    f"{dist}: the config of {kind} '{name}' must subclass foci_core.parts.config.PartConfig"
                )
            alias_map = _normalise_aliases(aliases)
            for candidate in [name, *alias_map]:
                owner = self._owner(kind, candidate)
                if owner is not None:
                    raise PluginError(
                        f"duplicate {kind} name '{candidate}': registered by {owner.distribution} "
                        f"and by {dist}; uninstall one of them, rename the part, or skip a plugin with "
                        f"FOCI_PLUGINS=no:<name>"
                    )
            for alias, preset in alias_map.items():
                unknown = set(preset) - set(config_class.model_fields)
                if unknown:
                    raise PluginError(
                        f"{dist}: alias '{alias}' of {kind} '{name}' presets unknown parameter(s) {sorted(unknown)}"
                    )
            spec = PluginSpec(
                kind, name, factory, config_class, summary or _summary_of(factory), alias_map, dist, version, info.name
            )
            self.plugins[kind][name] = spec
            for alias in alias_map:
                self.aliases[kind][alias] = name

        return register

    def _register_task(self, info: PluginInfo):
        def register(spec: TaskSpec, simulator: str = "maniskill") -> None:
            if not isinstance(spec, TaskSpec):
                raise PluginError(
                    f"{info.source}: foci_register_task must register TaskSpec objects, not {type(spec).__name__}"
                )
            if spec.grounding_difficulty not in GROUNDING_DIFFICULTIES:
                raise PluginError(
                    f"{info.source}: task '{spec.name}' has grounding_difficulty "
                    f"{spec.grounding_difficulty!r}; accepted: {', '.join(GROUNDING_DIFFICULTIES)}"
                )
            if spec.name in self.tasks:
                other = self.tasks[spec.name].distribution
                raise PluginError(
                    f"duplicate task name '{spec.name}': registered by {other} and by {info.distribution}"
                )
            self.tasks[spec.name] = TaskEntry(spec, simulator, info.distribution, info.version, info.name)

        return register

    def _owner(self, kind: str, name: str) -> PluginSpec | None:
        if name in self.plugins[kind]:
            return self.plugins[kind][name]
        if name in self.aliases[kind]:
            return self.plugins[kind][self.aliases[kind][name]]
        return None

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

    def _broken_note(self) -> str:
        if not self.broken:
            return ""
        names = ", ".join(f"'{i.name}'" for i in self.broken)
        return f" (plugin {names} failed to load: see `foci plugins`)"

    def resolve(self, kind: str, name: str) -> tuple[PluginSpec, dict[str, Any]]:
        """The spec behind a name or alias, and the parameters the alias presets."""
        self._check_kind(kind)
        if name in self.plugins[kind]:
            return self.plugins[kind][name], {}
        if name in self.aliases[kind]:
            spec = self.plugins[kind][self.aliases[kind][name]]
            return spec, dict(spec.aliases[name])
        available = ", ".join(self.all_names(kind)) or "none installed"
        raise PluginError(f"unknown {kind} '{name}'; available: {available}{self._broken_note()}")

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
        """Build a part. Its plugin's faults (the factory raising, or returning something that is
        not the kind's interface) raise `PluginFault` naming the part and its distribution."""
        spec, _ = self.resolve(kind, name)
        config = params if isinstance(params, PartConfig) else self.config_for(kind, name, params)
        factory = spec.load_factory()
        try:
            part = factory(config)
        except FociError:
            raise
        except Exception as exc:  # noqa: BLE001 (the plugin's bug, said to be so)
            raise PluginFault(f"{spec.label} failed to build: {_one_line(exc)}") from exc
        expected = INTERFACES[kind]
        if not isinstance(part, expected):
            raise PluginFault(
                f"{spec.label} built a {type(part).__name__}, not a {expected.__module__}.{expected.__name__}"
            )
        self._remember(part, spec)
        return part

    def _remember(self, part: Any, spec: PluginSpec) -> None:
        try:
            key = id(part)
            ref = weakref.ref(part, lambda _: self._built.pop(key, None))
        except TypeError:  # an object without weak references (__slots__): not traceable
            return
        self._built[id(part)] = (ref, spec)

    def spec_of(self, part: Any) -> PluginSpec | None:
        """The spec a live part was built from (None: not built by this registry)."""
        entry = self._built.get(id(part))
        if entry is None or entry[0]() is not part:
            return None
        return entry[1]

    def blame(self, exc: BaseException) -> str | None:
        """Whose code raised `exc` (see `foci_core.plugins.blame`); None: Foci's own."""
        return blame_of(self, exc)

    def task(self, name: str) -> TaskEntry:
        if name not in self.tasks:
            available = ", ".join(sorted(self.tasks)) or "none installed"
            raise PluginError(f"unknown task '{name}'; available: {available}{self._broken_note()}")
        return self.tasks[name]


def load_registry(extra_plugins: Iterable[Any] = ()) -> Registry:
    """A fresh registry of every installed plugin (plus `extra_plugins`, for tests, which are
    registered strictly: a mistake in one raises)."""
    registry = Registry()
    selection = PluginSelection.from_environment()
    if selection.autoload:
        registry.entry_point_names = {ep.name for ep in _entry_points()}
        # a name FOCI_PLUGINS gives that no plugin has is said (foci_cli warns), not ignored
        registry.unknown_selected = sorted(((selection.only or set()) | selection.skip) - registry.entry_point_names)
        for ep in _entry_points():
            dist = ep.dist.name if ep.dist else LOCAL_DIST
            info = PluginInfo(ep.name, dist, ep.dist.version if ep.dist else "", ep.value)
            if not selection.wants(ep.name):
                registry.manager.set_blocked(ep.name)
            if registry.manager.is_blocked(ep.name):
                info.status = "blocked"
                registry.sources[ep.name] = info
                continue
            if ep.name in registry.sources:
                other = registry.sources[ep.name]
                info.name = f"{ep.name} ({dist})"
                registry.set_aside(
                    info,
                    f"two plugins are named '{ep.name}': {other.distribution} and {dist}; uninstall one of them",
                    PluginError(ep.name),
                )
                continue
            try:
                module = ep.load()
            except SystemExit as exc:  # sys.exit at import: named, not a silent end of every command
                registry.set_aside(info, f"{info.source} called sys.exit({exc.code!r}) while importing", exc)
                continue
            except Exception as exc:  # noqa: BLE001 (a broken plugin must not take Foci down)
                registry.set_aside(info, f"{info.source} failed to import: {_one_line(exc)}", exc)
                continue
            registry._load_isolated(module, info)
    for module in extra_plugins:
        registry.add_plugin(module)
    return registry


_CACHED: Registry | None = None


def get_registry(refresh: bool = False) -> Registry:
    """The process-wide registry, loaded on first use."""
    global _CACHED
    if _CACHED is None or refresh:
        _CACHED = load_registry()
    return _CACHED
