"""The train stage on a pool of worker processes (`foci_core.running.training_pool`): with a
local executor, each task trains in a spawned process of its own, its checkpoint equal bit for
bit to the one this process trains; a task whose training fails is recorded and the others go
on; the serial executor trains here. The workers are real spawned processes that find the toy
plugins as installed ones (a fake distribution on sys.path); the policy really trains (torch)."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time

import pytest
from rich.console import Console

import foci_core.plugins.registry as registry_module
from foci_core.data.demofile import write_demos
from foci_core.recipes.recipe import build_recipe
from foci_core.running.pipeline import FAILED_FILE, Pipeline
from foci_core.running.training_pool import training_workers
from tests import toy_training
from tests.test_checkpoints import _framed
from tests.test_cli import FOCI
from tests.test_demofile import ENV, _demo
from tests.test_run_folders import _alive, _children, _wait_for


@pytest.fixture
def registry(tmp_path_factory, monkeypatch):
    site = toy_training.toy_training_site(tmp_path_factory.mktemp("site"))
    monkeypatch.setattr(sys, "path", [str(site), *sys.path])  # the workers inherit the parent's path
    monkeypatch.delenv("FOCI_DISABLE_PLUGIN_AUTOLOAD", raising=False)
    monkeypatch.setenv("FOCI_PLUGINS", "toy,toy-training")  # these alone, here and in the workers
    reg = registry_module.load_registry()
    monkeypatch.setattr(registry_module, "_CACHED", reg)
    return reg


def _run_folder(folder, tasks):
    for task in tasks:
        demos = [dataclasses.replace(_framed(_demo(seed)), task=task) for seed in (0, 1)]
        write_demos(folder / "demos" / f"{task}.h5", demos, env_info=ENV, versions={})
    return folder


def _train(registry, folder, executor, tasks=toy_training.TASKS, said=None):
    recipe = dict(toy_training.RECIPE, tasks=list(tasks), executor=executor)
    built = build_recipe(recipe, "<test>", registry=registry)
    Pipeline(built, folder, console=said or Console(quiet=True), registry=registry).run(["segments", "train"])


def _checkpoint(folder, task, name):
    return json.loads((folder / "checkpoints" / task / name).read_text())


def test_tasks_train_in_worker_processes_to_the_weights_they_get_here_and_a_failure_is_recorded(registry, tmp_path):
    tasks = (*toy_training.TASKS, toy_training.BROKEN)
    here, pool = _run_folder(tmp_path / "here", tasks), _run_folder(tmp_path / "pool", tasks)
    _train(registry, here, {"type": "serial"}, tasks)
    said = Console(record=True, width=200)
    _train(registry, pool, {"type": "local", "workers": 2}, tasks, said)
    pids = set()
    for task in toy_training.TASKS:
        assert _checkpoint(here, task, "trained_by.json")["pid"] == os.getpid()
        pids.add(_checkpoint(pool, task, "trained_by.json")["pid"])
        assert _checkpoint(pool, task, "weights.json") == _checkpoint(here, task, "weights.json")  # bit for bit
        assert (pool / "checkpoints" / task / "DONE").is_file()
        assert json.loads((pool / "checkpoints" / task / "training.json").read_text())["tasks"] == [task]
    assert os.getpid() not in pids and len(pids) == 2  # four tasks shared out over two workers
    # the task whose training failed in a worker is recorded as the serial stage records it
    failed = json.loads((pool / FAILED_FILE).read_text())
    assert failed == json.loads((here / FAILED_FILE).read_text())
    assert failed == {toy_training.BROKEN: f"train: task '{toy_training.BROKEN}': no interaction to learn (toy)"}
    assert not (pool / "checkpoints" / toy_training.BROKEN / "DONE").exists()
    text = said.export_text()
    assert "training 4 tasks on 2 processes" in text and "reusing" not in text and "Traceback" not in text
    # trained once: a second run reuses every checkpoint; the failed task alone is tried again, here
    said = Console(record=True, width=200)
    _train(registry, pool, {"type": "local", "workers": 2}, tasks, said)
    assert said.export_text().count("reusing") == 3 and "processes" not in said.export_text()


def test_the_number_of_training_processes():
    assert training_workers("serial", 0, 9, cores=2) == 1
    assert training_workers("ray", 0, 9, cores=8) == 1  # a cluster's workers may not see the run folder
    assert training_workers("local", 0, 9, cores=2) == 2
    assert training_workers("auto", 0, 9, cores=4) == 4
    assert training_workers("local", 3, 9, cores=8) == 3
    assert training_workers("local", 0, 1, cores=8) == 1  # one task: trained here, no pool


def test_ctrl_c_while_the_workers_train_stops_them_and_the_same_command_trains_again(registry, tmp_path):
    """Ctrl-C twice while both workers train: exit 130 with one line, the workers gone with the
    command, no checkpoint marked done; the same command then trains every task."""
    pytest.importorskip("psutil")
    import yaml

    folder = _run_folder(tmp_path / "run", toy_training.TASKS[:2])
    recipe = tmp_path / "recipe.yaml"
    settings = dict(toy_training.RECIPE, tasks=list(toy_training.TASKS[:2]), executor={"type": "local", "workers": 2})
    recipe.write_text(yaml.safe_dump(settings))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path), toy_training.PAUSE: "60"}
    command = [FOCI, "train", str(recipe), "--out", str(folder)]
    proc = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert _wait_for(lambda: len(_children(proc.pid)) >= 2, 120)
        time.sleep(5)  # both are in their trainings' pause
        workers = _children(proc.pid)
        for _ in range(2):
            proc.send_signal(signal.SIGINT)
            time.sleep(0.3)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and len([line for line in err.splitlines() if line.startswith("error:")]) == 1, err
    assert _wait_for(lambda: not _alive(workers), 15), f"workers left running: {_alive(workers)}"
    assert not any((folder / "checkpoints" / t / "DONE").exists() for t in toy_training.TASKS[:2])
    env[toy_training.PAUSE] = "0"
    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert all((folder / "checkpoints" / t / "DONE").is_file() for t in toy_training.TASKS[:2])
