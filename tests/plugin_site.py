"""A plugin package installed as a user would (`pip install`), into a folder of its own that a test
puts on PYTHONPATH, so that Foci's own environment is left as it was."""

import subprocess
import sys
from pathlib import Path


def install_into(package: Path, site: Path) -> Path:
    """pip-install the package folder `package` into `site` (no dependencies: Foci is already
    there); `site` is returned."""
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation", "--target", str(site)]
        + [str(package)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    return site
