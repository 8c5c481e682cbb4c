"""Collecting expert demonstrations: shared by `foci demos collect` and the pipeline's demos stage."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from .demofile import write_demos
from .interfaces import Simulator
from .types import Demo, TaskSpec


@dataclass
class Collection:
    demos: list[Demo] = field(default_factory=list)
    tried: int = 0
    failed_seeds: list[int] = field(default_factory=list)


def collect_demos(simulator: Simulator, task: TaskSpec, count: int, seed: int, max_attempts: int,
                  keep_failures: bool = False,
                  on_attempt: Callable[[Collection, int], None] | None = None) -> Collection:
    """Run the task's expert from seeds seed, seed+1, ... until `count` demos are kept or
    `max_attempts` seeds were tried. Failed demos are kept only with `keep_failures`."""
    out = Collection()
    while len(out.demos) < count and out.tried < max_attempts:
        current = seed + out.tried
        demo = simulator.expert_demo(task, current)
        out.tried += 1
        if demo.success or keep_failures:
            out.demos.append(demo)
        if not demo.success:
            out.failed_seeds.append(current)
        if on_attempt is not None:
            on_attempt(out, current)
    return out


def file_info(task: TaskSpec, demos: list[Demo]) -> tuple[dict[str, Any], dict[str, str]]:
    """(env_info, versions) for `write_demos`, from what the simulator put into the demos' meta."""
    meta = demos[0].meta if demos else {}
    versions = {k: str(meta.get(k, "")) for k in ("mani_skill", "sapien")}
    control_mode = meta.get("control_mode", "")
    # the env the demos ran in (a scaled variant under the object-scale perturbation) and its
    # kwargs, where every demo shares them (each demo's meta keeps its own)
    kwargs = [d.meta.get("env_kwargs", {}) for d in demos]
    shared = {k: v for k, v in (kwargs[0] if kwargs else {}).items() if all(kw.get(k) == v for kw in kwargs)}
    env_info = {"env_id": meta.get("env_id", task.env_id), "task": task.name, "robot": task.robot,
                "control_mode": control_mode, "max_episode_steps": 100_000,
                "env_kwargs": {"obs_mode": "none", "reward_mode": "none", "control_mode": control_mode,
                               "sim_backend": "physx_cpu",
                               "robot_uids": meta.get("robot_uid", ""), **shared}}
    return env_info, versions


def save_collection(path: Path, task: TaskSpec, demos: list[Demo]) -> int:
    env_info, versions = file_info(task, demos)
    return write_demos(path, demos, env_info=env_info, versions=versions)
