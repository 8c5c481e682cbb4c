"""A ManiSkill task as one unit: what Foci's task says (subtasks, objects) and what the `maniskill`
simulator needs to run it (the env, where each object is in it, the robot, the scripted expert).

Built-in tasks and a third-party plugin's tasks are made the same way:

    from foci_maniskill import maniskill_task

    PUSH_CUBE = maniskill_task("push-cube", "PushCube-v1", "Push the cube to the goal.",
                               [SubtaskSpec(...)], objects={"cube": "obj"},
                               expert="my_plugin.push:push_cube_expert")

and registered with `register(PUSH_CUBE, simulator="maniskill")` in `foci_register_task`.
Importing this module imports no SAPIEN, so `foci tasks` stays fast.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from foci_core.errors import PluginError
from foci_core.geometry.frames import FRAME_KINDS
from foci_core.types import GRIPPER, GROUNDING_DIFFICULTIES, ROBOT_BASE, InteractionKind, SubtaskSpec, TaskSpec

Camera = tuple[tuple[float, float, float], tuple[float, float, float]]  # (eye, target), metres


@dataclass(frozen=True)
class ManiSkillTask:
    """`TaskSpec.runtime` of a task the maniskill simulator runs."""

    # Foci object name -> attribute of the ManiSkill env holding it (an Actor, or a Link)
    objects: Mapping[str, str]
    # the scripted expert: a function taking a `foci_maniskill.motion.Mover` on the freshly reset
    # simulator, or "module:function" (imported when the first demo is recorded)
    expert: Callable[..., Any] | str
    robot_uid: str = "panda"  # ManiSkill's robot (PegInsertionSide accepts only panda_wristcam)
    # the env built under the object-scale perturbation (takes `object_scale`); None: none, so
    # the perturbation must stay at scale 1 for this task
    scaled_env_id: str | None = None
    # modules whose import registers the task's own envs with ManiSkill (`@register_env`)
    env_modules: tuple[str, ...] = field(default=())
    # (eye, target) of the front camera where its default place misses a task object on some
    # episodes (checked over 100 seeds by tests/test_camera_views.py); None: the default
    camera: Camera | None = None

    def load_expert(self, task: str) -> Callable[..., Any]:
        if callable(self.expert):
            return self.expert
        module, _, attr = str(self.expert).partition(":")
        try:
            return getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            raise PluginError(f"task '{task}': its expert '{self.expert}' cannot be loaded: {exc}") from exc

    def register_envs(self, task: str) -> None:
        for module in self.env_modules:
            try:
                importlib.import_module(module)
            except ImportError as exc:
                raise PluginError(
                    f"task '{task}': module {module} (which registers its env) cannot be imported: {exc}"
                ) from exc


def maniskill_task(
    name: str,
    env_id: str,
    description: str,
    subtasks: Sequence[SubtaskSpec],
    objects: Mapping[str, str],
    expert: Callable[..., Any] | str,
    *,
    suite: str = "relational",
    robot_uid: str = "panda",
    symmetries: Mapping[str, str] | None = None,
    scaled_env_id: str | None = None,
    env_modules: Sequence[str] = (),
    markers: Sequence[str] = (),
    camera: Camera | None = None,
    frames: Mapping[str, str] | None = None,
    jointed: Sequence[str] = (),
    grounding_difficulty: str = "easy",
) -> TaskSpec:
    """A TaskSpec whose runtime the maniskill simulator runs; the task objects are `objects`' keys,
    of which `markers` are seen but have no body (a goal drawn on the table); `frames` gives
    objects a functional frame (`foci_core.geometry.frames`); `jointed` names the objects that move only
    along an articulation's joint (`TaskSpec.jointed`); `grounding_difficulty` is "easy" or
    "hard" (thin or small objects, heavy occlusion, symmetric geometry).

    The names (objects, subtasks, markers, frames, joints, symmetries) and the expert's form are
    checked here, so such a mistake fails when the plugin loads; the env id and the env's
    attributes only once the env is made, at the task's first reset."""
    if not objects:
        raise PluginError(f"task '{name}': name at least one object (Foci name -> env attribute)")
    names = set(objects)
    for i, sub in enumerate(subtasks):
        for role, obj in (("source", sub.source), ("target", sub.target)):
            if obj not in names and not (role == "source" and obj == GRIPPER):
                raise PluginError(
                    f"task '{name}': subtask {i} names {role} '{obj}', which is not one of its "
                    f"objects ({', '.join(objects)})"
                )
        for role, obj in (("moves", sub.moves), ("goal", sub.goal), *(("touches", t) for t in sub.touches)):
            if obj and obj not in names and not (role == "goal" and obj == ROBOT_BASE):
                raise PluginError(
                    f"task '{name}': subtask {i} names {role} '{obj}', which is not one of its "
                    f"objects ({', '.join(objects)})"
                )
    unknown = set(symmetries or {}) - names
    if unknown:
        raise PluginError(f"task '{name}': symmetries of unknown objects {sorted(unknown)}")
    unknown = set(markers) - names
    if unknown:
        raise PluginError(f"task '{name}': markers {sorted(unknown)} are not among its objects")
    unknown = set(frames or {}) - (names - set(markers))
    if unknown:
        raise PluginError(f"task '{name}': frames of {sorted(unknown)}, which are not among its bodies")
    bad = {k for k in (frames or {}).values() if k not in FRAME_KINDS}
    if bad:
        raise PluginError(f"task '{name}': unknown object frames {sorted(bad)}; known: {', '.join(FRAME_KINDS)}")
    unknown = set(jointed) - (names - set(markers))
    if unknown:
        raise PluginError(f"task '{name}': jointed objects {sorted(unknown)}, which are not among its bodies")
    if grounding_difficulty not in GROUNDING_DIFFICULTIES:
        raise PluginError(
            f"task '{name}': grounding_difficulty {grounding_difficulty!r}; accepted: "
            f"{', '.join(GROUNDING_DIFFICULTIES)}"
        )
    if not (callable(expert) or (isinstance(expert, str) and ":" in expert)):
        raise PluginError(f"task '{name}': expert must be a function or 'module:function', not {expert!r}")
    camera = None if camera is None else (tuple(map(float, camera[0])), tuple(map(float, camera[1])))
    runtime = ManiSkillTask(dict(objects), expert, robot_uid, scaled_env_id, tuple(env_modules), camera)
    return TaskSpec(
        name=name,
        suite=suite,
        env_id=env_id,
        description=description,
        subtasks=tuple(subtasks),
        objects=tuple(objects),
        robot="panda",
        symmetries=dict(symmetries or {}),
        markers=tuple(markers),
        frames=dict(frames or {}),
        jointed=tuple(jointed),
        grounding_difficulty=grounding_difficulty,
        runtime=runtime,
    )


def runtime_of(task: TaskSpec) -> ManiSkillTask:
    """The maniskill runtime of `task`, or a one-line error naming what the task lacks."""
    if not isinstance(task.runtime, ManiSkillTask):
        raise PluginError(
            f"task '{task.name}' does not say how the maniskill simulator runs it: its "
            "TaskSpec.runtime is not a foci_maniskill.ManiSkillTask (build it with "
            "foci_maniskill.maniskill_task)"
        )
    return task.runtime


def grasp_subtask(target: str, what: str, verb: str = "pick up") -> SubtaskSpec:
    """The usual first subtask: the gripper closes on `target` ("pick up the red cube")."""
    return SubtaskSpec(InteractionKind.GOI, GRIPPER, target, f"{verb} the {what}", "close")
