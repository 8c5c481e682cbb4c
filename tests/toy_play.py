"""A plugin with one small, real policy, `toy-play`, for tests of whole evaluations without a
simulator: it learns the seeds of its demos and "plays" an episode by a rule of the episode's
seed and what it learnt (it never touches the simulator), taking `pause` seconds per episode;
and `toy-recorder`, a simulator that only records demos, for `foci demos collect`.

Loaded in-process as an extra plugin, or through an entry point of a fake distribution
(`toy_play_site`) so that a real `foci` subprocess finds it.
"""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

from pydantic import Field

from foci_core import hookimpl
from foci_core.errors import DataFileError, FociError
from foci_core.parts.config import PolicyConfig, SimulatorConfig
from foci_core.parts.interfaces import Policy, Simulator
from foci_core.types import EpisodeFailure, EpisodeResult

WEIGHTS = "weights.json"


class PlayConfig(PolicyConfig):
    evaluation_settings = ("pause",)

    offset: int = Field(0, ge=0, description="a model setting: fixed by the checkpoint")
    pause: float = Field(0.0, ge=0, le=60, description="seconds each episode takes")


class PlayPolicy(Policy):
    """Succeeds where the episode's seed plus what it learnt is even (toy)."""

    config_class = PlayConfig

    def __init__(self, config=None):
        super().__init__(config)
        self.learnt: int | None = None

    def train(self, demos, task, out_dir, progress=None):
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        learnt = sum(d.seed for d in demos) + self.config.offset
        (Path(out_dir) / WEIGHTS).write_text(json.dumps({"task": task.name, "learnt": learnt}))
        return Path(out_dir)

    def is_checkpoint(self, folder):
        return (Path(folder) / WEIGHTS).is_file()

    def load(self, checkpoint):
        path = Path(checkpoint) / WEIGHTS
        if not path.is_file():
            raise DataFileError(f"{checkpoint}: no {WEIGHTS}")
        self.learnt = int(json.loads(path.read_text())["learnt"])

    def run_episode(self, simulator, task, seed):
        time.sleep(self.config.pause)
        success = (seed + self.learnt) % 2 == 0
        return EpisodeResult(task.name, seed, success, None if success else EpisodeFailure.EXECUTION, "toy rule")


class _Scene:
    """Like SAPIEN's scene: freed once a demo is recorded, its destructor running Python code."""

    def __init__(self, interrupted: bool):
        self.interrupted = interrupted

    def __del__(self):
        if self.interrupted:  # a Ctrl-C that arrives while the destructor runs: Python drops it
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)


class RecorderConfig(SimulatorConfig):
    pass


class RecordingSimulator(Simulator):
    """`toy-recorder`: records a small real demo per seed without a physics scene (for
    `foci demos collect`); the scene of seed INTERRUPTED_SEED is freed as a Ctrl-C arrives."""

    INTERRUPTED_SEED = 1

    def expert_demo(self, task, seed):
        from tests.test_demofile import _demo

        demo = _demo(int(seed))
        demo.task = task.name
        scene = _Scene(int(seed) == self.INTERRUPTED_SEED)
        del scene  # the KeyboardInterrupt raised in its __del__ is printed as ignored, not raised
        return demo

    def _not_here(self, *args, **kwargs):
        raise FociError("toy-recorder only records demos")

    reset = observe = object_poses = object_mesh = collision_objects = qpos = tcp_pose = _not_here
    gripper_closed = execute = set_gripper = is_grasping = success = _not_here


@hookimpl
def foci_register_policy(register):
    register("toy-play", PlayPolicy, config=PlayConfig)


@hookimpl
def foci_register_simulator(register):
    register("toy-recorder", RecordingSimulator, config=RecorderConfig, summary="records toy demos")


def toy_play_site(folder: Path, root: Path) -> dict[str, str]:
    """A fake distribution `foci-toy-play` in `folder` whose entry point loads this module; the
    environment variables a `foci` subprocess needs to find it (and the tests package)."""
    info = folder / "foci_toy_play-0.1.dist-info"
    info.mkdir(parents=True, exist_ok=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: foci-toy-play\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[foci]\ntoy-play = tests.toy_play\n")
    # after them, the caller's own path (a checkout's plugins ahead of an installed copy's)
    return {"PYTHONPATH": os.pathsep.join(filter(None, [str(folder), str(root), os.environ.get("PYTHONPATH")]))}
