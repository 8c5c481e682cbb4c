"""What a subtask's spec implies for its moves: the contacts it intends, what is held during it,
whether its source is carried and whether it ends in the compliant approach."""

from __future__ import annotations

from foci_core.types import GRIPPER, SubtaskSpec, TaskSpec


def allowed_contacts(subtask: SubtaskSpec) -> set[tuple[str, str]]:
    """The intended contact of a subtask: the gripper with the object to grasp or push, the held
    object with its target and with what else it is meant to touch (and the gripper with the
    held object). Not the hand with the target of a held object: a finger between a cube and
    the one it is placed next to pushes that one away."""
    if subtask.kind.value == "GOI":
        return {(GRIPPER, subtask.target)}
    return {
        (subtask.source, subtask.target),
        (GRIPPER, subtask.source),
        *((subtask.source, other) for other in subtask.touches),
    }


def ends_compliant(subtask: SubtaskSpec) -> bool:
    """Whether a subtask's segment ends in the compliant final approach (when asked for): a held
    object brought to its target; not a grasp, and not a push, which must press on."""
    return subtask.kind.value == "OOI" and not subtask.moves


def carried(task: TaskSpec, subtask: SubtaskSpec) -> bool:
    """Whether the subtask's source, once held, is lifted and carried (not a drawer or a lever,
    which move only along their joint)."""
    return subtask.source not in task.jointed


def approach_contacts(subtask: SubtaskSpec) -> set[tuple[str, str]]:
    """Contacts allowed on the free way to a subtask's first waypoint: none with the target,
    which is touched only on the tracked part that follows (a tool that swept through the cube
    it should hook would push it away); the hand keeps touching what it holds."""
    if subtask.kind.value == "GOI":
        return set()
    return {(GRIPPER, subtask.source)}


def held_object(task: TaskSpec, index: int) -> str | None:
    """The object in the hand during subtask `index` (the target of the last grasp before it)."""
    held = None
    for spec in task.subtasks[:index]:
        if spec.gripper_event == "close" and spec.kind.value == "GOI":
            held = spec.target
        elif spec.gripper_event == "open":
            held = None
    return held


def passengers(task: TaskSpec, index: int) -> set[str]:
    """The objects riding on the one held during subtask `index`: those an earlier subtask put
    onto or into it (an OOI that ends with the hand opening) and none has taken since. A drawer
    pushed shut carries the cube inside it, so the cube is not an obstacle in the drawer's way."""
    held = held_object(task, index)
    if held is None:
        return set()
    riding: set[str] = set()
    for spec in task.subtasks[:index]:
        if spec.kind.value == "OOI" and spec.target == held and spec.gripper_event == "open":
            riding.add(spec.source)
        elif spec.kind.value == "GOI" and spec.gripper_event == "close":
            riding.discard(spec.target)
    return riding
