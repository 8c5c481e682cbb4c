"""A plugin whose policy really trains (a small torch model, seeded, on one thread) on the toy
tasks' demos, for tests of the train stage's pool of worker processes: its checkpoint holds the
weights and the process that trained them. Loaded through a fake distribution (`toy_training_site`)
so that spawned workers find it as they find any installed plugin."""

from __future__ import annotations

import dataclasses
import json
import os
import time
from pathlib import Path

from foci_core import hookimpl
from foci_core.errors import FociError
from foci_core.parts.config import PolicyConfig
from foci_core.parts.interfaces import Policy
from foci_core.types import EpisodeFailure, EpisodeResult
from tests.toy_plugins import TOY_RECIPE, TOY_TASK

TASKS = ("toy-stack-a", "toy-stack-b", "toy-stack-c")
BROKEN = "toy-stack-broken"  # its training fails with a one-line error
PAUSE = "TOY_TRAINING_PAUSE"  # seconds each training waits before it starts
RECIPE = {**TOY_RECIPE, "name": "toy-training", "tasks": list(TASKS), "policy": "toy-torch"}


class TorchPolicy(Policy):
    """Fits a small MLP from the demos' TCP positions to their next ones (toy, but real torch)."""

    config_class = PolicyConfig

    def train(self, demos, task, out_dir, progress=None, segments=None):
        import numpy as np
        import torch

        if task.name == BROKEN:
            raise FociError(f"task '{task.name}': no interaction to learn (toy)")
        time.sleep(float(os.environ.get(PAUSE, 0)))  # a training long enough to be interrupted
        torch.set_num_threads(1)
        torch.manual_seed(0)
        tcp = np.concatenate([np.asarray(d.tcp_poses.translation, dtype=np.float32) for d in demos])
        x, y = torch.from_numpy(tcp[:-1]), torch.from_numpy(tcp[1:])
        model = torch.nn.Sequential(torch.nn.Linear(3, 64), torch.nn.ReLU(), torch.nn.Linear(64, 3))
        optimiser = torch.optim.Adam(model.parameters(), lr=1e-2)
        for _ in range(200):
            optimiser.zero_grad()
            loss = torch.nn.functional.mse_loss(model(x), y)
            loss.backward()
            optimiser.step()
        weights = {k: v.tolist() for k, v in model.state_dict().items()}
        (Path(out_dir) / "weights.json").write_text(json.dumps({"weights": weights, "loss": loss.item()}))
        (Path(out_dir) / "trained_by.json").write_text(json.dumps({"pid": os.getpid()}))
        return Path(out_dir)

    def load(self, checkpoint):
        pass

    def run_episode(self, simulator, task, seed):
        return EpisodeResult(task.name, seed, False, EpisodeFailure.EXECUTION, "the toy does not act")


@hookimpl
def foci_register_task(register):
    for name in (*TASKS, BROKEN):
        register(dataclasses.replace(TOY_TASK, name=name), simulator="toy-sim")


@hookimpl
def foci_register_policy(register):
    register("toy-torch", TorchPolicy, config=PolicyConfig)


def toy_training_site(folder: Path) -> Path:
    """A fake distribution `foci-toy-training` in `folder` whose entry points load the toy
    plugins and this module; `folder` goes on sys.path (spawned workers inherit it)."""
    info = folder / "foci_toy_training-0.1.dist-info"
    info.mkdir(parents=True, exist_ok=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: foci-toy-training\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[foci]\ntoy = tests.toy_plugins\ntoy-training = tests.toy_training\n")
    return folder
