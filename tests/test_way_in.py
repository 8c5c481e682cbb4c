"""A segment that starts with the held object already inside its target (a peg part way into its
hole, where the change points cut the demo) is entered from outside, along its own first stretch
carried on backwards (`Executor.way_in`)."""

from __future__ import annotations

import numpy as np
import pytest

from foci_core.geometry.se3 import Pose
from foci_core.types import CollisionObject, Mesh, PlanningScene
from tests.box_meshes import boxes


def _box_mesh(half) -> Mesh:
    return boxes(((0.0, 0.0, 0.0), half))


@pytest.fixture()
def executor():
    from foci_core.plugins.registry import get_registry
    from foci_policies.config import ExecutionSettings
    from foci_policies.execution import Executor

    return Executor(None, None, get_registry().build("embodiment", "panda", {}), ExecutionSettings())


def _segment(xs) -> Pose:
    """TCP waypoints along +x at the given x, pointing down."""
    down = np.diag([1.0, -1.0, -1.0])
    return Pose(np.stack([Pose.from_rt(down, np.array([x, 0.0, 0.1])).matrix for x in xs]))


def _scene(executor, held: bool = True) -> PlanningScene:
    # the target: a 10 cm cube centred at (0.1, 0, 0.1), its near face at x = 0.05; the held
    # object: a 4 cm long bar reaching 4 cm ahead of the TCP along +x
    target = CollisionObject("box", Pose.from_rt(None, np.array([0.1, 0.0, 0.1])), _box_mesh([0.05, 0.05, 0.05]))
    bar = CollisionObject(
        "peg", Pose.from_rt(np.diag([1.0, -1.0, -1.0]), np.array([0.02, 0.0, 0.0])), _box_mesh([0.02, 0.005, 0.005])
    )
    robot_tcp_to_bar = executor.embodiment.to_robot(Pose.from_rt(None, np.zeros(3)))  # panda: the TCP itself
    assert np.allclose(robot_tcp_to_bar.matrix, np.eye(4))
    return PlanningScene([target], bar if held else None, set())


def test_a_segment_starting_inside_its_target_is_entered_from_outside(executor):
    segment = _segment([0.04, 0.06, 0.08])  # the bar's tip 3 cm into the box at the first waypoint
    out = executor.way_in(segment, _scene(executor), "box")
    assert len(out) == len(segment) + 1
    assert np.allclose(out.matrix[1:], segment.matrix)
    entry = out.matrix[0]
    assert np.allclose(entry[:3, :3], segment.matrix[0, :3, :3])  # the first waypoint's orientation
    assert np.allclose(entry[1:3, 3], segment.matrix[0, 1:3, 3])  # on the segment's line, behind it
    # the tip (x + 0.04) at least 1 cm short of the face at 0.05, and not more than a step further
    tip = entry[0, 3] + 0.04
    assert 0.05 - 0.015 - 1e-9 <= tip <= 0.05 - 0.01 + 1e-9


def test_a_segment_starting_clear_of_its_target_or_holding_nothing_is_left_alone(executor):
    clear = _segment([-0.02, 0.0, 0.06])  # the tip 3 cm short of the face
    assert executor.way_in(clear, _scene(executor), "box") is clear
    inside = _segment([0.04, 0.06, 0.08])
    assert executor.way_in(inside, _scene(executor, held=False), "box") is inside  # a grasp: nothing held
    assert executor.way_in(inside, _scene(executor), "drawer") is inside  # the target is not in the scene
    assert executor.way_in(_segment([0.04, 0.04]), _scene(executor), "box").matrix.shape[0] == 2  # no stretch


def test_the_way_in_can_be_turned_off(executor):
    from foci_policies.config import ExecutionSettings
    from foci_policies.execution import Executor

    inside = _segment([0.04, 0.06, 0.08])
    assert len(executor.way_in(inside, _scene(executor), "box")) == 4
    off = Executor(None, None, executor.embodiment, ExecutionSettings(way_in=False))
    assert off.way_in(inside, _scene(off), "box") is inside


def test_what_else_a_subtask_touches_is_an_allowed_contact_and_must_be_a_task_object():
    """A pyramid's top cube rests on both cubes below: its contact with the one that is not the
    target is intended too (`SubtaskSpec.touches`), and a name that is no task object is refused
    when the task is defined."""
    from foci_core.errors import PluginError
    from foci_core.plugins.registry import get_registry
    from foci_core.types import InteractionKind, SubtaskSpec
    from foci_maniskill.taskdef import maniskill_task
    from foci_policies.subtask_rules import allowed_contacts

    top = get_registry().task("stack-pyramid").spec.subtasks[3]
    assert ("cube_c", "cube_a") in allowed_contacts(top) and ("cube_c", "cube_b") in allowed_contacts(top)
    first = get_registry().task("stack-pyramid").spec.subtasks[1]
    assert ("cube_a", "cube_c") not in allowed_contacts(first)
    # the hand holds the red cube: it may touch that cube, never the green one it goes next to
    assert ("gripper", "cube_a") in allowed_contacts(first) and ("gripper", "cube_b") not in allowed_contacts(first)
    with pytest.raises(PluginError, match="subtask 0 names touches 'lid', which is not one of its objects"):
        maniskill_task(
            "t",
            "StackCube-v1",
            "d",
            [SubtaskSpec(InteractionKind.OOI, "a", "b", "put a on b", "open", touches=("lid",))],
            {"a": "cubeA", "b": "cubeB"},
            expert="x",
        )
