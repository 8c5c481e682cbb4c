"""A trained run folder opened again to play chosen episodes as `foci eval` plays them, for the
benchmark and diagnosis scripts: the run's own recipe (with `--set` changes), its checkpoints
found and checked as `foci eval` finds them, each episode's parts restarted from its seed, and
the policy acting on the guarded simulator. What the simulator knows beyond that (`truth`) is
for reading after an episode, to say how it ended; never for the policy."""

from __future__ import annotations

import sys
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from foci_core.errors import FociError
from foci_core.recipes.recipe import Recipe, load_recipe
from foci_core.running.built_parts import Parts
from foci_core.running.checkpoints import checkpoints_in
from foci_core.types import EpisodeResult


@dataclass
class OpenRun:
    recipe: Recipe
    parts: Parts
    checkpoints: dict[str, Path]
    _loaded: str | None = field(default=None, repr=False)

    def play(self, task: str, seed: int) -> EpisodeResult:
        """Episode `seed` of `task`, as `foci eval` plays it (its checkpoint loaded once)."""
        if task not in self.checkpoints:
            raise FociError(f"the run has no checkpoint for task '{task}'; it has: {', '.join(self.checkpoints)}")
        if self._loaded != task:
            self.parts.policy.load(self.checkpoints[task])
            self._loaded = task
        spec = self.parts.registry.task(task).spec
        self.parts.begin_episode(seed)  # the parts' per-episode state, as the evaluation sets it
        return self.parts.policy.run_episode(self.parts.simulator, spec, seed)

    def truth(self) -> Any:
        """The simulator itself, to read how an episode ended (diagnosis only)."""
        return self.parts.true_simulator()

    def close(self) -> None:
        self.parts.close()


def open_run(run_dir: Path, overrides: Iterable[str] = (), replace_parts: Mapping[str, str] | None = None) -> OpenRun:
    """The run folder `run_dir` (its `recipe.yaml` and checkpoints), with `overrides`
    (`key=value` as `--set` takes them) and parts replaced (`{"pose_estimator": "gt"}`)."""
    run_dir = Path(run_dir)
    recipe = load_recipe(run_dir / "recipe.yaml", overrides, replace_parts=replace_parts)
    return OpenRun(recipe, Parts(recipe), checkpoints_in(run_dir, recipe))


def eval_command(
    recipe: Path, checkpoint: Path, out: Path, episodes: int, executor: str = "serial", sets: Iterable[str] = ()
) -> list[str]:
    """The `foci eval` command line a benchmark runs in a fresh process: `episodes` x 1 run of
    the checkpoint into `out` (made afresh), on `executor`, no episode plots, with `--set` changes."""
    argv = [str(Path(sys.executable).with_name("foci")), "eval", str(recipe), "--checkpoint", str(checkpoint)]
    argv += ["--episodes", str(episodes), "--runs", "1", "--out", str(out), "--fresh", "--executor", executor]
    for change in ["evaluation.plot_episodes=[]", *sets]:
        argv += ["--set", change]
    return argv
