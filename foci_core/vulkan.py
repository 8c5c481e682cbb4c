"""Point SAPIEN at a Vulkan driver without the user exporting anything.

SAPIEN needs a Vulkan device even for physics only. Where no GPU driver is installed, the set-up
puts the SwiftShader software driver into the virtual environment (`<venv>/share/foci/
swiftshader`); this module finds it and sets the loader's variables before SAPIEN is imported.
"""

from __future__ import annotations

import glob
import os
import sys
from pathlib import Path

_GPU_ICD_DIRS = ("/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d", "/usr/local/nvidia/share/vulkan/icd.d")
_ICD_VARS = ("VK_ICD_FILENAMES", "VK_DRIVER_FILES")


def gpu_icd_files() -> list[str]:
    files: list[str] = []
    for d in _GPU_ICD_DIRS:
        for pattern in ("*nvidia*.json", "*radeon*.json", "*intel*.json"):
            files.extend(glob.glob(os.path.join(d, pattern)))
    return files


def swiftshader_icd() -> Path | None:
    candidates = []
    if os.environ.get("FOCI_SWIFTSHADER_ICD"):
        candidates.append(Path(os.environ["FOCI_SWIFTSHADER_ICD"]))
    candidates.append(Path(sys.prefix) / "share" / "foci" / "swiftshader" / "vk_swiftshader_icd.json")
    for c in candidates:
        if c.is_file():
            return c
    return None


def configure_vulkan() -> str:
    """Set up the environment for SAPIEN's Vulkan loader; return which driver will be used.

    Returns "user" (the user's own VK_ICD_FILENAMES), "gpu", "swiftshader" or "none".
    """
    if any(os.environ.get(v) for v in _ICD_VARS):
        return "user"
    if gpu_icd_files():
        return "gpu"
    icd = swiftshader_icd()
    if icd is not None:
        os.environ["VK_ICD_FILENAMES"] = str(icd)
        os.environ["VK_DRIVER_FILES"] = str(icd)
        return "swiftshader"
    return "none"
