"""Checks of the machine for `foci doctor`: each dependency, its version, and the fix if missing.

Core checks what core needs (Python, its own libraries); every plugin adds the checks of what its
parts need through the `foci_doctor_checks` hook, and a plugin that failed to load is a failed
check of its own. Core holds no list of plugin libraries.
"""

from __future__ import annotations

import importlib
import platform
import sys
import warnings
from collections.abc import Iterable
from dataclasses import dataclass
from importlib import metadata
from typing import TYPE_CHECKING

from foci_core.plugins.registry import get_registry

if TYPE_CHECKING:
    from foci_core.plugins.registry import Registry

INSTALL_FIX = "run `bash scripts/install.sh` from the Foci checkout (installs into .venv)"
# What foci_core itself imports (pyproject's required dependencies).
CORE_LIBRARIES = ("numpy", "scipy", "pydantic", "pyyaml", "pluggy", "typer", "rich", "matplotlib", "h5py")


@dataclass
class Check:
    name: str
    ok: bool
    detail: str
    fix: str = ""
    source: str = "foci"  # who asked for the check: "foci" (core) or a plugin's name

    def to_dict(self) -> dict:
        return {"name": self.name, "ok": self.ok, "detail": self.detail, "fix": self.fix, "source": self.source}


def package_check(label: str, module: str, dist: str, fix: str = INSTALL_FIX) -> Check:
    """Whether `module` imports; its distribution's version if it does."""
    try:
        with warnings.catch_warnings():  # e.g. SAPIEN warns when it uses its own Vulkan loader
            warnings.simplefilter("ignore")
            importlib.import_module(module)
        return Check(label, True, metadata.version(dist))
    except Exception as exc:  # noqa: BLE001 (any import failure is what the user needs to see)
        return Check(label, False, f"cannot import {module}: {exc}".splitlines()[0], fix)


def versions_of(names: Iterable[str]) -> dict[str, str | None]:
    """Installed version of each distribution (None: not installed)."""
    out: dict[str, str | None] = {}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def run_checks(probe_devices: bool = True, registry: Registry | None = None) -> list[Check]:
    registry = registry or get_registry()
    checks = [
        Check("python", sys.version_info >= (3, 10), platform.python_version(), "Foci needs Python 3.10 or newer")
    ]
    checks += [
        package_check(name, "yaml" if name == "pyyaml" else name, name)
        for name in ("numpy", "pydantic", "pluggy", "pyyaml")
    ]
    for info, answer in registry.call_each("foci_doctor_checks", probe_devices=probe_devices):
        answer = [] if answer is None else answer
        if not isinstance(answer, (list, tuple)) or not all(isinstance(c, Check) for c in answer):
            checks.append(
                Check(
                    f"plugin {info.name}",
                    False,
                    f"its foci_doctor_checks returned {type(answer).__name__}, "
                    "not a list of foci_core.plugins.doctor.Check",
                    f"a fault of {info.distribution}: report it to its authors",
                    source=info.name,
                )
            )
            continue
        for check in answer:
            check.source = info.name
            checks.append(check)
    for info in registry.broken:  # includes plugins whose doctor hook itself raised
        checks.append(
            Check(
                f"plugin {info.name}",
                False,
                info.error,
                f"reinstall {info.distribution}, or skip it with FOCI_PLUGINS=no:{info.name}",
                source=info.name,
            )
        )
    return checks
