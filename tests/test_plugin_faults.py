"""A plugin's faults are reported as its own, through the real `foci` command: a plugin that fails
to import is set aside (the others still work, and `foci plugins` names it); a part that raises
is named with its distribution in one line, its traceback behind --debug / FOCI_DEBUG=1."""

from __future__ import annotations

import json
import os
import textwrap
from pathlib import Path

import pytest

from tests.test_cli import run_foci

BROKEN = "import foci_no_such_module_anywhere  # what a plugin with a missing dependency does\n"

FAULTY = '''
from foci_core import hookimpl
from foci_core.parts.interfaces import Segmenter
from foci_segmentation.synthetic import TASK


class Divider(Segmenter):
    """Divides by zero (a bug)."""

    def segment(self, demo, task):
        return [1 / 0]


@hookimpl
def foci_register_segmenter(register):
    register("divider", Divider)


@hookimpl
def foci_register_task(register):
    register(TASK, simulator="none")
'''


@pytest.fixture(scope="module")
def fake_plugins(tmp_path_factory) -> Path:
    """A distribution `foci-fake` with two entry points: `broken` (fails to import) and `faulty`."""
    site = tmp_path_factory.mktemp("site")
    info = site / "foci_fake-0.2.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: foci-fake\nVersion: 0.2\n")
    (info / "entry_points.txt").write_text("[foci]\nbroken = foci_fake_broken\nfaulty = foci_fake_faulty\n")
    (site / "foci_fake_broken.py").write_text(BROKEN)
    (site / "foci_fake_faulty.py").write_text(textwrap.dedent(FAULTY))
    return site


def _env(site: Path, **extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("FOCI_")}
    return dict(env, PYTHONPATH=str(site), **extra)


def test_a_plugin_that_fails_to_import_leaves_the_others_working(fake_plugins):
    proc = run_foci("plugins", env=_env(fake_plugins))
    assert proc.returncode == 0, proc.stderr
    assert "pelt" in proc.stdout and "divider" in proc.stdout  # the others loaded
    assert proc.stderr.strip() == ""  # `foci plugins` lists the broken one instead of warning
    assert (
        "broken: plugin 'broken' from foci-fake 0.2 failed to import: "
        "ModuleNotFoundError: No module named 'foci_no_such_module_anywhere'" in " ".join(proc.stdout.split())
    )
    assert "FOCI_PLUGINS=no:broken" in proc.stdout
    data = json.loads(run_foci("plugins", "--json", env=_env(fake_plugins), check=True).stdout)
    status = {s["name"]: s["status"] for s in data["sources"]}
    assert status["broken"] == "broken" and status["faulty"] == "loaded" and status["segmentation"] == "loaded"

    tasks = run_foci("tasks", "--json", env=_env(fake_plugins))  # any other command still runs
    assert tasks.returncode == 0
    assert "stack-cube" in {t["name"] for t in json.loads(tasks.stdout)["tasks"]}
    warning = [line for line in tasks.stderr.splitlines() if line.strip()]
    assert len(warning) == 1 and "failed to import" in warning[0] and "FOCI_PLUGINS=no:broken" in warning[0]
    assert "Traceback" not in tasks.stderr

    quiet = run_foci("tasks", "--json", env=_env(fake_plugins, FOCI_PLUGINS="no:broken"))
    assert quiet.returncode == 0 and quiet.stderr.strip() == ""


def test_a_part_that_raises_is_named_with_its_distribution(fake_plugins, tmp_path):
    from foci_core.data.demofile import write_demos
    from foci_segmentation.synthetic import TASK, synthetic_demos

    demos, _ = synthetic_demos(1, seed=3)
    path = tmp_path / "one.h5"
    write_demos(path, demos, env_info={"env_id": TASK.env_id, "task": TASK.name}, versions={})
    env = _env(fake_plugins, FOCI_PLUGINS="no:broken")
    proc = run_foci("segment", str(path), "--segmenter", "divider", env=env)
    assert proc.returncode == 1
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert (
        "segmenter 'divider' (plugin 'faulty' from foci-fake 0.2) failed: ZeroDivisionError: division by "
        "zero; a fault of that plugin, not of your input (--debug or FOCI_DEBUG=1 shows the traceback)"
    ) in " ".join(proc.stderr.split())

    debug = run_foci("--debug", "segment", str(path), "--segmenter", "divider", env=env)
    assert debug.returncode == 1 and "Traceback" in debug.stderr and "1 / 0" in debug.stderr
    env_debug = run_foci("segment", str(path), "--segmenter", "divider", env=dict(env, FOCI_DEBUG="1"))
    assert "Traceback" in env_debug.stderr
