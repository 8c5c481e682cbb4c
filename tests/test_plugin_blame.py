"""Whose fault it is, through the real `foci` command: a plugin that calls sys.exit (at import or
in a hook) is named instead of every command ending without a word; FOCI_PLUGINS naming no
installed plugin is said; a full disk is the machine's fault, not the plugin's whose write
failed; a fault inside a third-party task's code is that task's distribution's."""

from __future__ import annotations

import os
import textwrap
from pathlib import Path

import pytest

from tests.test_cli import run_foci

EXITS_AT_IMPORT = "import sys\nsys.exit(3)  # what a plugin's module-level `main()` guard gone wrong does\n"
EXITS_IN_HOOK = """
import sys
from foci_core import hookimpl


@hookimpl
def foci_register_segmenter(register):
    sys.exit("no licence")
"""


def _site(folder: Path, modules: dict[str, str]) -> Path:
    info = folder / "foci_exits-0.3.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: foci-exits\nVersion: 0.3\n")
    (info / "entry_points.txt").write_text("[foci]\n" + "".join(f"{name} = {name}\n" for name in modules))
    for name, text in modules.items():
        (folder / f"{name}.py").write_text(textwrap.dedent(text))
    return folder


def _env(site: Path, **extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("FOCI_")}
    return dict(env, PYTHONPATH=str(site), **extra)


@pytest.fixture(scope="module")
def exits(tmp_path_factory) -> Path:
    return _site(tmp_path_factory.mktemp("site"), {"exits_at_import": EXITS_AT_IMPORT, "exits_in_hook": EXITS_IN_HOOK})


def test_a_plugin_calling_sys_exit_is_named_and_the_others_still_work(exits):
    proc = run_foci("tasks", "--json", env=_env(exits))
    assert proc.returncode == 0, proc.stderr
    assert '"stack-cube"' in proc.stdout or '"tasks"' in proc.stdout
    warnings = " ".join(proc.stderr.split())
    assert "plugin 'exits_at_import' from foci-exits 0.3 called sys.exit(3) while importing" in warnings
    assert "plugin 'exits_in_hook' from foci-exits 0.3 called sys.exit('no licence')" in warnings
    assert "Traceback" not in proc.stderr
    listed = run_foci("plugins", env=_env(exits))
    assert listed.returncode == 0 and "called sys.exit(3)" in " ".join(listed.stdout.split())


def test_foci_plugins_naming_no_installed_plugin_is_said():
    proc = run_foci("tasks", "--json", env=_env(Path("/nonexistent"), FOCI_PLUGINS="nonsense,no:segmentatoin"))
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert any("FOCI_PLUGINS names 'nonsense', which no installed plugin is called" in line for line in lines), lines
    assert any("'segmentatoin'" in line and "installed: " in line and "segmentation" in line for line in lines), lines


def test_a_full_disk_is_the_machines_fault():
    """The error torch raises writing to a full device (a real one: /dev/full), as a policy's
    checkpoint save meets it, is named as the machine's fault."""
    torch = pytest.importorskip("torch")
    from foci_core.files import environment_fault

    if not Path("/dev/full").exists():
        pytest.skip("no /dev/full here")
    try:
        with open("/dev/full", "wb") as f:
            torch.save({"weights": torch.zeros(4096)}, f)
    except Exception as exc:  # noqa: BLE001 (whatever torch raises for it)
        fault = environment_fault(exc)
    else:
        pytest.fail("writing to /dev/full succeeded")
    assert fault is not None and "no space left" in fault
    assert environment_fault(ValueError("a plugin's own bug")) is None
    assert "out of memory" in environment_fault(MemoryError())


THIRD_PARTY_TASKS = """
from foci_core import hookimpl
from foci_core.types import GRIPPER, InteractionKind, SubtaskSpec
from foci_maniskill import maniskill_task


def buggy_expert(mv):
    return {}["no such key"]  # the expert's own bug


def _task(name, env_id):
    return maniskill_task(name, env_id, "Push the cube forward.",
                          [SubtaskSpec(InteractionKind.GOI, GRIPPER, "cube", "push the cube", "none")],
                          objects={"cube": "obj"}, expert=buggy_expert, suite="bad")


@hookimpl
def foci_register_task(register):
    register(_task("misspelt-push", "PushCubee-v1"), simulator="maniskill")
    register(_task("buggy-push", "PushCube-v1"), simulator="maniskill")
"""


@pytest.fixture(scope="module")
def third_party_tasks(tmp_path_factory) -> Path:
    pytest.importorskip("foci_maniskill")
    folder = tmp_path_factory.mktemp("tasks")
    info = folder / "foci_badtask-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: foci-badtask\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[foci]\nbadtask = foci_badtask\n")
    (folder / "foci_badtask.py").write_text(THIRD_PARTY_TASKS)
    return folder


@pytest.mark.sim
@pytest.mark.parametrize(
    "task, expected",
    [
        (
            "misspelt-push",
            "task 'misspelt-push' (plugin 'badtask' from foci-badtask 0.1, its env id 'PushCubee-v1') "
            "failed: NameNotFound",
        ),
        ("buggy-push", "plugin 'badtask' from foci-badtask 0.1 failed: KeyError"),
    ],
)
def test_a_third_party_tasks_fault_is_its_distributions(third_party_tasks, tmp_path, task, expected):
    proc = run_foci(
        "demos", "collect", "-t", task, "-n", "1", "--out", str(tmp_path / "d.h5"), env=_env(third_party_tasks)
    )
    assert proc.returncode == 1, proc.stderr
    line = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
    assert len(line) == 1 and expected in " ".join(line[0].split()), proc.stderr
    assert "maniskill" not in line[0].split("failed:")[0]
