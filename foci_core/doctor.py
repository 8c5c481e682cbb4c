"""Checks of the machine for `foci doctor`: each dependency, its version, and the fix if missing."""

from __future__ import annotations

import importlib
import json
import os
import platform
import subprocess
import sys
import warnings
from dataclasses import dataclass
from importlib import metadata

from .vulkan import configure_vulkan

INSTALL_FIX = "run `bash scripts/install.sh` from the Foci checkout (installs into .venv)"


@dataclass
class Check:
    name: str
    ok: bool
    detail: str
    fix: str = ""

    def to_dict(self) -> dict:
        return {"name": self.name, "ok": self.ok, "detail": self.detail, "fix": self.fix}


def _package(label: str, module: str, dist: str, fix: str = INSTALL_FIX) -> Check:
    try:
        with warnings.catch_warnings():  # SAPIEN warns when it uses its own Vulkan loader
            warnings.simplefilter("ignore")
            importlib.import_module(module)
        return Check(label, True, metadata.version(dist))
    except Exception as exc:  # any import failure is what the user needs to see
        return Check(label, False, f"cannot import {module}: {exc}".splitlines()[0], fix)


_RENDER_PROBE = """
import json, sapien.render as r
s = r.get_device_summary()
names = [l.split(':', 1)[1].strip() for l in s.splitlines() if l.startswith(('GPU:', 'CPU:'))]
print(json.dumps(names))
"""


def render_device_check(timeout: float = 120.0) -> Check:
    """Ask SAPIEN for its render devices in a child process (a broken driver can abort it)."""
    driver = configure_vulkan()
    fix = ("no Vulkan driver: run `bash scripts/install.sh` (installs SwiftShader into .venv) or "
           "install your GPU's Vulkan driver")
    try:
        proc = subprocess.run([sys.executable, "-W", "ignore", "-c", _RENDER_PROBE], capture_output=True, text=True,
                              timeout=timeout, env=dict(os.environ))
    except subprocess.TimeoutExpired:
        return Check("render device", False, f"SAPIEN did not answer in {timeout:.0f} s", fix)
    names: list[str] = []
    if proc.returncode == 0:
        try:
            names = json.loads(proc.stdout.strip().splitlines()[-1])
        except (ValueError, IndexError):
            names = []
    if not names:
        return Check("render device", False, f"none found (driver: {driver})", fix)
    return Check("render device", True, f"{', '.join(names)} (driver: {driver})")


def run_checks(render: bool = True) -> list[Check]:
    checks = [Check("python", sys.version_info >= (3, 10), platform.python_version(),
                    "Foci needs Python 3.10 or newer")]
    checks.append(_package("torch", "torch", "torch", "pip install torch==2.13.0 (the CPU wheel)"))
    checks.append(_package("sapien", "sapien", "sapien"))
    if render:
        checks.append(render_device_check())
    checks.append(_package("mani-skill", "mani_skill", "mani-skill"))
    checks.append(_package("open3d", "open3d", "open3d"))
    checks.append(_package("pinocchio", "pinocchio", "pin"))
    checks.append(_package("fcl", "fcl", "python-fcl"))
    checks.append(_package("ruptures", "ruptures", "ruptures"))
    return checks
