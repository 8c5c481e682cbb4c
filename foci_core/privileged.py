"""Privileged simulator state, and the guard that keeps policies from reading it.

A simulator knows what no real robot does: every object's true pose, the obstacle list, the
contacts behind `is_grasping`, the success check. A policy may read these only to score an
episode or to label its failure, or in a variant that says it is an upper bound (the `gt` pose
estimator, `planning_scene: privileged`, `labels: privileged`). Each such read names why:

    with privileged("scoring"):
        truth = observation.object_poses[name]

The pipeline hands a policy a `GuardedSimulator` and demos whose recorded object poses are
guarded: outside a `privileged(...)` block, reading them raises `PrivilegedAccessError`. Every
read is counted by its reason, and an episode's row in results.jsonl lists the counts, so a
results file says what each episode knew.
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections import Counter
from collections.abc import Iterator, Mapping
from contextvars import ContextVar
from typing import Any

import numpy as np

from .errors import FociError

# Reads that leave a policy honest: they decide how an episode is scored, never what it does.
SCORING = "scoring"
FAILURE_LABEL = "failure-label"
HONEST_REASONS = frozenset({SCORING, FAILURE_LABEL})
# Reads that make a variant an upper bound; each belongs to a setting that names it.
GT_POSE = "gt-pose"  # the `gt` pose estimator
PLANNING_SCENE = "planning-scene"  # policy.execution.planning_scene: privileged
LABELS = "labels"  # policy.labels: privileged
GT_MASKS = "gt-masks"  # grounding: render-ids (the renderer's segmentation)
REASONS = HONEST_REASONS | {GT_POSE, PLANNING_SCENE, LABELS, GT_MASKS}

_reason: ContextVar[str | None] = ContextVar("foci_privileged_reason", default=None)
_reads: ContextVar[Counter | None] = ContextVar("foci_privileged_reads", default=None)


class PrivilegedAccessError(FociError):
    """A policy read simulator state that a real robot would not have."""


@contextlib.contextmanager
def privileged(reason: str) -> Iterator[None]:
    """Allow reads of privileged state inside the block, counted under `reason`."""
    if reason not in REASONS:
        raise ValueError(f"unknown reason {reason!r} for a privileged read; reasons: {sorted(REASONS)}")
    token = _reason.set(reason)
    try:
        yield
    finally:
        _reason.reset(token)


def check_read(what: str) -> None:
    """Raise unless inside a `privileged(...)` block; count the read under its reason."""
    reason = _reason.get()
    if reason is None:
        raise PrivilegedAccessError(
            f"{what} is privileged simulator state: a policy may read it only for scoring or "
            "failure labels (inside `with privileged(...)`), or in a variant named as privileged")
    counter = _reads.get()
    if counter is not None:
        counter[reason] += 1


@contextlib.contextmanager
def counting_reads() -> Iterator[Counter]:
    """Count the privileged reads made inside the block (reason -> count)."""
    counter: Counter = Counter()
    token = _reads.set(counter)
    try:
        yield counter
    finally:
        _reads.reset(token)


class GuardedPoses(Mapping):
    """A read-only name -> pose mapping whose every read goes through `check_read`."""

    def __init__(self, poses: Mapping[str, Any], what: str = "object poses"):
        self._poses = dict(poses)
        self._what = what

    def __getitem__(self, name: str) -> Any:
        check_read(f"{self._what} ['{name}']")
        return self._poses[name]

    def __iter__(self) -> Iterator[str]:
        check_read(self._what)
        return iter(self._poses)

    def __len__(self) -> int:
        check_read(self._what)
        return len(self._poses)

    def __contains__(self, name: object) -> bool:
        check_read(self._what)
        return name in self._poses

    def unguarded(self) -> dict[str, Any]:
        """The plain mapping, for code that is not a policy (writing files, scoring tools)."""
        return dict(self._poses)

    def __repr__(self) -> str:
        return f"GuardedPoses({self._what}, {len(self._poses)} objects)"


class GuardedSegmentation:
    """The renderer's segmentation of one camera picture, behind the guard: which of the
    picture's points (indices into `CameraFrame.points`) lie on each task object, on the robot
    and on the rest of the scene, as the simulator's render ids say."""

    def __init__(self, objects: Mapping[str, np.ndarray], robot: np.ndarray | None,
                 scene: np.ndarray | None):
        self._objects = {name: np.asarray(idx, np.int64) for name, idx in objects.items()}
        self._robot = None if robot is None else np.asarray(robot, np.int64)
        self._scene = None if scene is None else np.asarray(scene, np.int64)

    def read(self) -> tuple[dict[str, np.ndarray], np.ndarray | None, np.ndarray | None]:
        """(object -> point indices, robot's point indices, scene's point indices)."""
        check_read("the camera's segmentation (render ids)")
        return dict(self._objects), self._robot, self._scene

    def unguarded(self) -> tuple[dict[str, np.ndarray], np.ndarray | None, np.ndarray | None]:
        """The indices, for code that is not a policy (writing demo files)."""
        return dict(self._objects), self._robot, self._scene

    def __repr__(self) -> str:
        return f"GuardedSegmentation({len(self._objects)} objects)"


def guard_observation(observation: Any) -> Any:
    """The observation with its true object poses behind the guard."""
    if observation is None or isinstance(observation.object_poses, GuardedPoses):
        return observation
    return dataclasses.replace(observation, object_poses=GuardedPoses(observation.object_poses,
                                                                      "observation.object_poses"))


def guard_demo(demo: Any) -> Any:
    """The demo with its recorded object tracks and its observations' true poses guarded."""
    if isinstance(demo.object_poses, GuardedPoses):
        return demo
    return dataclasses.replace(
        demo, object_poses=GuardedPoses(demo.object_poses, "demo.object_poses (recorded tracks)"),
        observations={k: guard_observation(o) for k, o in demo.observations.items()})


def unguarded(poses: Mapping[str, Any]) -> dict[str, Any]:
    """A plain dict of `poses`, guarded or not, without counting a read (for file writers)."""
    return poses.unguarded() if isinstance(poses, GuardedPoses) else dict(poses)


class GuardedSimulator:
    """What a policy sees of a simulator: the camera, the object models and the robot's own state.

    `object_poses()`, `collision_objects()`, `is_grasping()` and `success()` go through the
    guard; observations and execution records come back with their object poses guarded. Any
    attribute not listed here (the backend's env, say) is refused, so nothing leaks by accident.
    """

    # proprioception, the camera, commands, and the object models (the known-model assumption)
    _OPEN = frozenset({"reset", "observe", "object_mesh", "qpos", "tcp_pose", "gripper_closed",
                       "set_gripper", "robot_description", "robot_base_pose", "dt", "commanded_qpos",
                       "joint_limits", "task_objects", "wrist_force", "gripper_width"})

    def __init__(self, simulator: Any):
        self._sim = simulator

    @property
    def inner(self) -> Any:
        """The simulator itself (for the pipeline; a policy has no use for it)."""
        return self._sim

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_") or name not in self._OPEN:
            raise AttributeError(f"'{name}' of the simulator is not available to a policy")
        value = getattr(self._sim, name)
        if name in ("reset", "observe"):
            def observed(*args: Any, **kwargs: Any) -> Any:
                return guard_observation(value(*args, **kwargs))
            return observed
        if name == "set_gripper":
            def gripper(*args: Any, **kwargs: Any) -> Any:
                return _guard_records(value(*args, **kwargs))
            return gripper
        return value

    def execute(self, trajectory: Any) -> Any:
        return _guard_records(self._sim.execute(trajectory))

    def object_poses(self) -> Any:
        check_read("simulator.object_poses()")
        return self._sim.object_poses()

    def collision_objects(self) -> Any:
        check_read("simulator.collision_objects()")
        return self._sim.collision_objects()

    def is_grasping(self, name: str) -> bool:
        check_read(f"simulator.is_grasping('{name}') (contacts)")
        return self._sim.is_grasping(name)

    def success(self) -> bool:
        check_read("simulator.success()")
        return self._sim.success()


def _guard_records(records: Any) -> Any:
    if isinstance(records, dict) and "objects" in records:
        return {**records, "objects": GuardedPoses(records["objects"], "execution records' object poses")}
    return records
