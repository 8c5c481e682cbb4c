"""What `foci doctor` checks for this plugin: SAPIEN, its render device, ManiSkill."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from foci_core.plugins.doctor import Check, package_check
from foci_core.vulkan import configure_vulkan

_RENDER_PROBE = """
import json, sapien.render as r
s = r.get_device_summary()
names = [l.split(':', 1)[1].strip() for l in s.splitlines() if l.startswith(('GPU:', 'CPU:'))]
print(json.dumps(names))
"""


def render_device_check(timeout: float = 120.0) -> Check:
    """Ask SAPIEN for its render devices in a child process (a broken driver can abort it)."""
    driver = configure_vulkan()
    fix = (
        "no Vulkan driver: run `bash scripts/install.sh` (installs SwiftShader into .venv) or "
        "install your GPU's Vulkan driver"
    )
    try:
        proc = subprocess.run(
            [sys.executable, "-W", "ignore", "-c", _RENDER_PROBE],
            capture_output=True,
            text=True,
            timeout=timeout,
            env=dict(os.environ),
        )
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


def checks(probe_devices: bool) -> list[Check]:
    out = [package_check("sapien", "sapien", "sapien")]
    if probe_devices:
        out.append(render_device_check())
    out.append(package_check("mani-skill", "mani_skill", "mani-skill"))
    return out
