"""Which installed plugins load: the entry points of the group `foci`, narrowed by FOCI_PLUGINS."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from importlib import metadata


@dataclass
class PluginSelection:
    """Which entry points to load, from FOCI_DISABLE_PLUGIN_AUTOLOAD and FOCI_PLUGINS."""

    autoload: bool = True
    only: set[str] | None = None
    skip: set[str] = field(default_factory=set)

    @classmethod
    def from_environment(cls) -> PluginSelection:
        autoload = os.environ.get("FOCI_DISABLE_PLUGIN_AUTOLOAD", "").strip() in ("", "0")
        raw = os.environ.get("FOCI_PLUGINS")
        if raw is None:
            return cls(autoload)
        items = [n.strip() for n in raw.split(",") if n.strip()]
        skip = {n[3:].strip() for n in items if n.startswith("no:")}
        only = {n for n in items if not n.startswith("no:")}
        # "FOCI_PLUGINS=" (empty) loads none, as an empty list of wanted plugins says
        return cls(autoload, only if only or not skip else None, skip)

    def wants(self, name: str) -> bool:
        return name not in self.skip and (self.only is None or name in self.only)


def _entry_points() -> list[metadata.EntryPoint]:
    eps = list(metadata.entry_points(group=ENTRY_POINT_GROUP))
    # One distribution may be seen twice (an editable install beside a build); keep the first.
    seen: set[tuple[str, str]] = set()
    unique = []
    for ep in eps:
        key = (ep.name, ep.value)
        if key not in seen:
            seen.add(key)
            unique.append(ep)
    return sorted(unique, key=lambda ep: (ep.dist.name if ep.dist else "", ep.name))


ENTRY_POINT_GROUP = "foci"
