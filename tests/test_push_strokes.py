"""A push's path (`foci_policies.pushing.push_path`): from the object as it is to the reach the
demo pushed it to, nothing where it is near enough, and further by the hand's lag where a stroke
from rest is pushed again (`execution.push_again`)."""

from __future__ import annotations

import numpy as np

from foci_core.geometry.se3 import Pose
from foci_policies.pushing import MIN_PUSH, PushGoal, push_path

FRAME = Pose.from_rt(None, [0.1, 0.0, 0.0])  # the goal frame: a marker 10 cm along x
GOAL = PushGoal(np.array([0.0, 1.0, 0.0]), reach=0.0)  # push along +y until level with it


def at(y: float) -> Pose:
    return Pose.from_rt(None, [0.1, y, 0.02])


def test_a_push_ends_at_the_demos_reach_and_keeps_the_objects_height():
    path = push_path(at(-0.2), FRAME, GOAL)
    assert len(path) == 20
    assert np.allclose(path.translation[-1], [0.1, 0.0, 0.02])
    assert np.all(np.diff(path.translation[:, 1]) > 0)


def test_nothing_is_pushed_nearer_than_least_and_a_stroke_again_goes_on_by_the_lag():
    short = at(-0.004)  # 4 mm short
    assert len(push_path(short, FRAME, GOAL)) == 0  # under the first stroke's 5 mm
    assert 0.004 < MIN_PUSH
    again = push_path(short, FRAME, GOAL, least=0.003, beyond=0.007)
    assert np.isclose(again.translation[-1, 1], 0.007)  # 4 mm to the reach, then 7 mm of lag
    assert len(push_path(at(0.001), FRAME, GOAL, least=0.003, beyond=0.007)) == 0  # past it: none
