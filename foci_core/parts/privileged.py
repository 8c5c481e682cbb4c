"""Privileged simulator state, and the guard that keeps policies from reading it.

A simulator knows what no real robot does: every object's true pose, the obstacle list, the
contacts behind `is_grasping`, the success check. A policy may read these only to score an
episode or to label its failure, or in a variant that says it is an upper bound (the `gt` pose
estimator, `planning_scene: privileged`, `labels: privileged`, `grounding: render-ids`). Each
such read names why:

    with privileged("scoring"):
        truth = observation.object_poses[name]

The honest reasons are always open. Any other is open only to a part the pipeline built and
granted the reasons it declares (`Part.privileged_reasons`, e.g. the `gt` estimator's
`gt-pose`), while that part's code runs, or inside a `granted(...)` block of a script or test;
a plugin's own code cannot grant, so a policy that builds a `gt` estimator of its own, or opens
`privileged("gt-pose")` itself, is refused. The pipeline hands a policy a
`GuardedSimulator` (which does not give the simulator behind it away) and demos whose recorded
object poses are guarded: outside a `privileged(...)` block, reading them raises
`PrivilegedAccessError`. Every read is counted by its reason, and an episode's row in
results.jsonl lists the counts, so a results file says what each episode knew.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import sys
import weakref
from collections import Counter
from collections.abc import Iterable, Iterator, Mapping
from contextvars import ContextVar
from typing import Any

import numpy as np

from foci_core.errors import FociError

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
_granted: ContextVar[frozenset[str]] = ContextVar("foci_privileged_granted", default=frozenset())
_part_grants: weakref.WeakKeyDictionary[Any, frozenset[str]] = weakref.WeakKeyDictionary()
_unhashable_grants: dict[int, tuple[Any, frozenset[str]]] = {}  # a part that defines __eq__ only


class PrivilegedAccessError(FociError):
    """A policy read simulator state that a real robot would not have."""


@functools.lru_cache(maxsize=1)
def _plugin_packages() -> frozenset[str]:
    """The top-level packages of every installed Foci plugin (entry-point group `foci`)."""
    from importlib import metadata

    return frozenset(
        ep.value.split(":")[0].split(".")[0]
        for ep in metadata.entry_points(group="foci")
        if ep.value.split(".")[0] != "foci_core"
    )


def _caller(depth: int) -> Any:
    """The frame `depth` calls up, past contextlib's frames."""
    frame: Any = sys._getframe(depth + 1)
    while frame is not None and frame.f_globals.get("__name__", "").startswith("contextlib"):
        frame = frame.f_back
    return frame


def _refuse_plugin_caller(frame: Any, what: str) -> None:
    module = "" if frame is None else str(frame.f_globals.get("__name__", ""))
    if module.split(".")[0] in _plugin_packages():
        raise PrivilegedAccessError(
            f"{module} tried to {what}: only the pipeline grants privileged reads, "
            "for the reasons the recipe's parts declare"
        )


def _check_reasons(reasons: frozenset[str]) -> None:
    unknown = sorted(reasons - REASONS)
    if unknown:
        raise ValueError(f"unknown reason(s) {unknown} for a privileged read; reasons: {sorted(REASONS)}")


def grant_part(part: Any) -> None:
    """Open to `part`'s code the privileged reasons it declares (`Part.privileged_reasons`): the
    pipeline calls this for each part of the recipe it builds, and for nothing else."""
    _refuse_plugin_caller(_caller(1), "grant a part privileged reads")
    reasons = frozenset(part.privileged_reasons())
    _check_reasons(reasons)
    try:
        _part_grants[part] = reasons
    except TypeError:  # unhashable: kept by identity (and alive, as the pipeline keeps its parts)
        _unhashable_grants[id(part)] = (part, reasons)


@contextlib.contextmanager
def granted(reasons: Iterable[str]) -> Iterator[None]:
    """Open `privileged(reason)` for `reasons` inside the block, for a script or a test that
    reads as a part would (a benchmark labelling demos as `labels: privileged` does). A
    plugin's code may not: a policy that could grant itself would make the guard a courtesy."""
    _refuse_plugin_caller(_caller(1), "grant privileged reads")
    reasons = frozenset(reasons)
    _check_reasons(reasons)
    token = _granted.set(_granted.get() | reasons)
    try:
        yield
    finally:
        _granted.reset(token)


def _granted_here(reason: str, frame: Any) -> bool:
    """Whether `reason` is open: honest, granted to the block, or to a part whose code is running."""
    if reason in HONEST_REASONS or reason in _granted.get():
        return True
    while frame is not None:
        owner = frame.f_locals.get("self")
        if owner is not None:
            try:
                if reason in _part_grants.get(owner, ()):
                    return True
            except TypeError:  # an unhashable `self`: granted by identity, if at all
                held = _unhashable_grants.get(id(owner))
                if held is not None and held[0] is owner and reason in held[1]:
                    return True
        frame = frame.f_back
    return False


@contextlib.contextmanager
def privileged(reason: str) -> Iterator[None]:
    """Allow reads of privileged state inside the block, counted under `reason`: always for the
    honest reasons, else only where it is granted (`grant_part`, `granted`)."""
    if reason not in REASONS:
        raise ValueError(f"unknown reason {reason!r} for a privileged read; reasons: {sorted(REASONS)}")
    if not _granted_here(reason, _caller(1)):
        raise PrivilegedAccessError(
            f"a privileged read for '{reason}' was not granted here: a part reads "
            "privileged state only for a reason it declares (Part.privileged_reasons: "
            "the gt estimator, planning_scene: privileged, labels: privileged, grounding: "
            "render-ids) and the pipeline granted it when it built the recipe's parts"
        )
    token = _reason.set(reason)
    try:
        yield
    finally:
        _reason.reset(token)


def check_read(what: str, only: str | None = None) -> None:
    """Raise unless inside a `privileged(...)` block (of the reason `only`, where given); count
    the read under its reason."""
    reason = _reason.get()
    if reason is None:
        raise PrivilegedAccessError(
            f"{what} is privileged simulator state: a policy may read it only for scoring or "
            "failure labels (inside `with privileged(...)`), or in a variant named as privileged"
        )
    if only is not None and reason != only:
        raise PrivilegedAccessError(f"{what} is read only under the privileged reason '{only}', not '{reason}'")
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

    def __init__(self, objects: Mapping[str, np.ndarray], robot: np.ndarray | None, scene: np.ndarray | None):
        self._objects = {name: np.asarray(idx, np.int64) for name, idx in objects.items()}
        self._robot = None if robot is None else np.asarray(robot, np.int64)
        self._scene = None if scene is None else np.asarray(scene, np.int64)

    def read(self) -> tuple[dict[str, np.ndarray], np.ndarray | None, np.ndarray | None]:
        """(object -> point indices, robot's point indices, scene's point indices)."""
        # its own reason only: scoring never needs the render ids, so the honest reasons, open to
        # every policy, do not open them
        check_read("the camera's segmentation (render ids)", only=GT_MASKS)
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
    return dataclasses.replace(
        observation, object_poses=GuardedPoses(observation.object_poses, "observation.object_poses")
    )


def guard_demo(demo: Any) -> Any:
    """The demo with its recorded object tracks and its observations' true poses guarded."""
    if isinstance(demo.object_poses, GuardedPoses):
        return demo
    states = getattr(demo, "env_states", None)
    return dataclasses.replace(
        demo,
        object_poses=GuardedPoses(demo.object_poses, "demo.object_poses (recorded tracks)"),
        observations={k: guard_observation(o) for k, o in demo.observations.items()},
        **({"env_states": GuardedPoses(states, "demo.env_states (the simulator's state)")} if states else {}),
    )


def unguarded(poses: Mapping[str, Any]) -> dict[str, Any]:
    """A plain dict of `poses`, guarded or not, without counting a read (for file writers)."""
    return poses.unguarded() if isinstance(poses, GuardedPoses) else dict(poses)


class GuardedSimulator:
    """What a policy sees of a simulator: the camera, the object models and the robot's own state.

    `object_poses()`, `collision_objects()`, `is_grasping()` and `success()` go through the
    guard; observations and execution records come back with their object poses guarded, and,
    given a `grounder` (`foci_core.parts.grounding.Grounder`: the recipe's grounding), with each task
    object's, the robot's and the scene's points as that grounding found them in the camera's
    frame, never the simulator's own cut. Any attribute not listed here (the backend's env, say)
    is refused, and the simulator itself is kept in a closure, not an attribute, so nothing
    leaks by accident.
    """

    # proprioception, the camera, commands, and the object models (the known-model assumption)
    _OPEN = frozenset(
        {
            "reset",
            "observe",
            "object_mesh",
            "qpos",
            "tcp_pose",
            "gripper_closed",
            "set_gripper",
            "robot_description",
            "robot_base_pose",
            "dt",
            "commanded_qpos",
            "joint_limits",
            "task_objects",
            "wrist_force",
            "gripper_width",
        }
    )

    __slots__ = ("_attribute",)

    def __init__(self, simulator: Any, grounder: Any = None):
        def attribute(name: str) -> Any:
            if name == "reset" and grounder is not None:

                def reset(task: Any, seed: int) -> Any:
                    observation = simulator.reset(task, seed)
                    grounder.start(simulator, task)
                    return grounder.observation(observation)

                return reset
            if name == "observe" and grounder is not None:
                return lambda *args, **kwargs: grounder.observation(simulator.observe(*args, **kwargs))
            return getattr(simulator, name)

        object.__setattr__(self, "_attribute", attribute)

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("a guarded simulator is read only")

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_") or name not in self._OPEN:
            raise AttributeError(f"'{name}' of the simulator is not available to a policy")
        value = self._attribute(name)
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
        return _guard_records(self._attribute("execute")(trajectory))

    def object_poses(self) -> Any:
        check_read("simulator.object_poses()")
        return self._attribute("object_poses")()

    def collision_objects(self) -> Any:
        check_read("simulator.collision_objects()")
        return self._attribute("collision_objects")()

    def is_grasping(self, name: str) -> bool:
        check_read(f"simulator.is_grasping('{name}') (contacts)")
        return self._attribute("is_grasping")(name)

    def success(self) -> bool:
        check_read("simulator.success()")
        return self._attribute("success")()


def _guard_records(records: Any) -> Any:
    if isinstance(records, dict) and "objects" in records:
        return {**records, "objects": GuardedPoses(records["objects"], "execution records' object poses")}
    return records
