"""What the registry holds: a loaded plugin (`PluginInfo`), a part it registered (`PluginSpec`) and a task
(`TaskEntry`), each as `foci plugins` and `foci tasks` show it."""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from foci_core.errors import PluginError
from foci_core.parts.config import PartConfig
from foci_core.types import TaskSpec


@dataclass
class PluginInfo:
    """One plugin (an entry point, or a module registered directly) and what became of it."""

    name: str  # the entry-point name: what FOCI_PLUGINS names
    distribution: str
    version: str
    module: str  # where its hooks live ("foci_segmentation.plugin")
    status: str = "loaded"  # loaded | blocked | broken
    error: str = ""
    exception: BaseException | None = field(default=None, repr=False, compare=False)  # for --debug

    @property
    def source(self) -> str:
        """ "plugin 'x' from dist 1.0": where a part comes from, as messages say it."""
        version = f" {self.version}" if self.version else ""
        return f"plugin '{self.name}' from {self.distribution}{version}"

    @property
    def package(self) -> str:
        """Code under this module path counts as this plugin's: the top-level package of an
        installed plugin, the module itself of one registered directly (a test's)."""
        return self.module if self.distribution == LOCAL_DIST else self.module.split(".", 1)[0]

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "distribution": self.distribution,
            "version": self.version,
            "module": self.module,
            "status": self.status,
            "error": self.error,
        }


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
    plugin: str = ""  # the registering plugin's name

    @property
    def label(self) -> str:
        version = f" {self.version}" if self.version else ""
        return f"{self.kind} '{self.name}' (plugin '{self.plugin}' from {self.distribution}{version})"

    def load_factory(self) -> Callable[[PartConfig], Any]:
        if isinstance(self.factory, str):
            module_name, _, attr = self.factory.partition(":")
            try:
                module = importlib.import_module(module_name)
                return getattr(module, attr)
            except (ImportError, AttributeError) as exc:
                raise PluginError(f"{self.label} cannot be loaded from '{self.factory}': {exc}") from exc
        return self.factory

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "name": self.name,
            "aliases": {a: p for a, p in self.aliases.items()},
            "plugin": self.plugin,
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
    plugin: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {
            **self.spec.to_dict(),
            "simulator": self.simulator,
            "plugin": self.plugin,
            "distribution": self.distribution,
            "version": self.version,
        }


def _summary_of(factory: Any) -> str:
    if isinstance(factory, str):  # not imported at registration: no docstring to read
        return ""
    doc = inspect.getdoc(factory)
    return doc.strip().splitlines()[0] if doc else ""


def _normalise_aliases(aliases: Mapping[str, Mapping[str, Any]] | Iterable[str] | None) -> dict[str, dict]:
    if not aliases:
        return {}
    if isinstance(aliases, Mapping):
        return {str(k): dict(v or {}) for k, v in aliases.items()}
    return {str(a): {} for a in aliases}


LOCAL_DIST = "(local)"
