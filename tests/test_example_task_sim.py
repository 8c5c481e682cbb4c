"""The second example package, a task on a ManiSkill env of its own (`examples/foci-task-coaster`,
written from the docs alone in under 150 lines): installed with pip, Foci lists its task under
its distribution and its expert records a successful demo. (`foci run` on its recipe, one
demo and 10 unseen episodes, is measured in docs/plugins.md, "A task on an env of its own".)"""

import json
import os
from pathlib import Path

import h5py
import pytest

from tests.plugin_site import install_into
from tests.test_cli import run_foci

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "foci-task-coaster"


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    target = tmp_path_factory.mktemp("site")
    install_into(EXAMPLE, target)
    return target


def test_the_example_package_is_under_150_lines():
    written = [EXAMPLE / "pyproject.toml", *EXAMPLE.glob("*.yaml"), *(EXAMPLE / "foci_task_coaster").glob("*.py")]
    files = [p for p in written if p.is_file()]  # not what pip's build leaves beside them
    assert len(files) == 5
    assert sum(len(p.read_text().splitlines()) for p in files) < 150


@pytest.mark.sim
def test_the_example_task_is_listed_and_its_expert_succeeds(site, tmp_path):
    env = dict(os.environ, PYTHONPATH=str(site))
    tasks = json.loads(run_foci("tasks", "--json", env=env, check=True).stdout)
    entry = next(t for t in tasks["tasks"] if t["name"] == "cube-on-coaster")
    assert entry["distribution"] == "foci-task-coaster"
    out = tmp_path / "coaster.h5"
    proc = run_foci("demos", "collect", "--task", "cube-on-coaster", "-n", "1", "--out", str(out), env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    with h5py.File(out) as f:
        assert bool(f["traj_0/success"][-1])
