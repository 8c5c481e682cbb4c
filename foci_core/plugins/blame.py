"""Whose code failed: the plugin (named by the built part or the plugin whose code raised) or the
task whose env id the error names, so that a fault is reported against the distribution that can fix it."""

from __future__ import annotations

import re
from typing import TYPE_CHECKING, Any

from foci_core.plugins.entries import PluginInfo

if TYPE_CHECKING:  # the registry calls these; a type only
    from foci_core.plugins.registry import Registry


def blame_of(registry: Registry, exc: BaseException) -> str | None:
    """Whose code raised `exc`: the innermost frame that is a plugin's, named by the built
    part running there (its `self`) or, for a plugin's plain function, by the part of that
    plugin it was called from (else the plugin itself); a task's env id named in the error
    blames the distribution that registered the task. None when no plugin code was running
    (a fault of Foci itself)."""
    frames = []
    tb = exc.__traceback__
    while tb is not None:
        frames.append(tb.tb_frame)
        tb = tb.tb_next
    loaded = [i for i in registry.sources.values() if i.status == "loaded" and i.package != "foci_core"]

    def plugin_of(frame: Any) -> PluginInfo | None:
        module = str(frame.f_globals.get("__name__", ""))
        return next((i for i in loaded if module == i.package or module.startswith(i.package + ".")), None)

    found: str | None = None
    for depth, frame in enumerate(reversed(frames)):
        owner = frame.f_locals.get("self")
        spec = registry.spec_of(owner) if owner is not None else None
        if spec is not None:
            found = spec.label
            break
        info = plugin_of(frame)
        if info is not None:
            outer = [
                registry.spec_of(f.f_locals.get("self"))
                for f in reversed(frames[: len(frames) - depth - 1])
                if f.f_locals.get("self") is not None
            ]
            part = next((s for s in outer if s is not None), None)
            found = part.label if part is not None and part.plugin == info.name else info.source
            break
    return (_task_blamed(registry, exc, found) if found else None) or found


def _task_blamed(registry: Registry, exc: BaseException, found: str | None) -> str | None:
    """The task whose env id the error names, when another distribution than the one that
    registered it ran the failing code (a misspelt env id is the task's, not the simulator's)."""
    text = str(exc)
    for entry in registry.tasks.values():
        env_id = entry.spec.env_id
        names = {env_id, env_id.rsplit("-v", 1)[0]} if env_id else set()
        if any(n and re.search(rf"(?<![\w-]){re.escape(n)}(?![\w])", text) for n in names):
            source = registry.sources.get(entry.plugin)
            label = source.source if source is not None else entry.distribution
            if found is not None and entry.distribution not in found:
                return f"task '{entry.spec.name}' ({label}, its env id {env_id!r})"
    return None
