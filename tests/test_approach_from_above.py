"""A held object's free move to a segment ends from above (`ExecutionSettings.approach_from_above`):
a straight rise where the arm is, the planned path to that height over the first waypoint, and a
straight descent onto it. pull-cube-tool's first waypoint has the hook hovering 7 mm over the
cube; a path that came at it sideways, from the tool's place on the table, skimmed the cube by the
planner's padding, and the loaded arm, lagging below its plan, knocked the cube away.

The real Panda kinematics and fcl-rrt planner; the arm stands still where the test puts it."""

from __future__ import annotations

import numpy as np
import pytest

from foci_core.types import PlanningScene
from foci_planning.scenes import HOME_Q, ROBOT_BASE, box, down_pose, table

HOVER = 0.007


class ArmAt:
    """The robot's state as the executor reads it (joints, TCP), standing at `q`."""

    def __init__(self, planner, q):
        self.q, self.planner = np.asarray(q, float), planner

    def qpos(self):
        return self.q

    def tcp_pose(self):
        return self.planner.forward_kinematics(self.q)


@pytest.fixture(scope="module")
def planner():
    from foci_core.plugins.registry import get_registry

    planner = get_registry().build("planner", "fcl-rrt", {})
    planner.setup({}, 0.05, ROBOT_BASE)
    return planner


def _executor(planner, q, **settings):
    from foci_core.plugins.registry import get_registry
    from foci_policies.config import ExecutionSettings
    from foci_policies.execution import Executor

    return Executor(
        ArmAt(planner, q), planner, get_registry().build("embodiment", "panda", {}), ExecutionSettings(**settings)
    )


def _scene(held: bool = True) -> PlanningScene:
    """A 4 cm cube on the table at x = 0.15; the hand holds a 4 cm block below the TCP."""
    obstacles = [table(), box("cube", [0.15, 0.0, 0.02], [0.02, 0.02, 0.02])]
    block = box("block", [0.0, 0.0, 0.02], [0.02, 0.02, 0.02]) if held else None  # TCP frame: z points down
    return PlanningScene(obstacles, attached=block)


def _ik(planner, pose):
    result = planner.plan_to_pose(HOME_Q, pose, PlanningScene([table()]))
    assert result.success, result.message
    return result.trajectory.positions[-1]


def test_a_held_objects_long_move_rises_goes_over_and_comes_straight_down(planner):
    start = _ik(planner, down_pose([-0.05, 0.0, 0.041]))
    waypoint = down_pose([0.15, 0.0, 0.04 + HOVER + 0.04])
    executor = _executor(planner, start)
    before, descent, arrive, seconds = executor._from_above(waypoint, _scene(), closed=True)
    assert descent is not None and len(before) == 2 and seconds > 0
    rise, path = before
    fk = planner.forward_kinematics
    lifted = fk(start).translation + [0.0, 0.0, 0.03]
    assert np.linalg.norm(fk(rise.positions[-1]).translation - lifted) < 0.002
    # the rise is straight up: every sample over the start
    assert max(np.linalg.norm(fk(q).translation[:2] - lifted[:2]) for q in rise.positions) < 0.003
    assert np.linalg.norm(fk(path.positions[-1]).translation - (waypoint.translation + [0, 0, 0.03])) < 0.002
    assert np.allclose(descent.matrix[0], waypoint.matrix)
    assert np.linalg.norm(fk(arrive).translation - waypoint.translation) < 0.002


def test_no_way_from_above_where_it_is_off_nothing_is_held_or_the_move_is_short(planner):
    start = _ik(planner, down_pose([-0.05, 0.0, 0.041]))
    waypoint = down_pose([0.15, 0.0, 0.04 + HOVER + 0.04])
    assert _executor(planner, start, approach_from_above=0.0)._from_above(waypoint, _scene(), True)[1] is None
    assert _executor(planner, start)._from_above(waypoint, _scene(held=False), True)[1] is None
    near = _ik(planner, down_pose([0.12, 0.0, 0.04 + HOVER + 0.04]))  # 3 cm away: less than twice the rise
    assert _executor(planner, near)._from_above(waypoint, _scene(), True) == ([], None, None, 0.0)
