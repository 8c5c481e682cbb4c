"""Where a pushing subtask's contact is found in a demo's track of the pushed object, and how a
static goal of a push is approached (no simulator)."""

from __future__ import annotations

import numpy as np

from foci_core.geometry.se3 import Pose
from foci_policies.pushing import contact_step


def _track(xyz) -> Pose:
    mats = np.repeat(np.eye(4)[None], len(xyz), axis=0)
    mats[:, :3, 3] = xyz
    return Pose(mats)


def test_an_object_settling_onto_the_table_is_not_a_contact():
    # PullCubeTool's cube as an estimated track first sees it: 6 mm up until the next observation
    # (step 20), on the table after it; the tool then pulls it from step 60
    xyz = np.zeros((100, 3))
    xyz[:20, 2] = 0.006
    xyz[60:, 0] = -0.004 * np.arange(1, 41)
    assert contact_step(_track(xyz), 0, 99) == 60
    xyz[60:, 0] = 0.0
    assert contact_step(_track(xyz), 0, 99) == 99  # nothing pushed it: no contact in the subtask
    xyz[40:, 1] = 0.006  # a push across the table, sideways
    assert contact_step(_track(xyz), 0, 99) == 39


def test_a_static_goal_of_a_push_is_approached_along_the_push():
    """goal-only's stand-off: along the TCP's approach axis for a grasp or a place, from behind
    the contact for a push (a hook or a peg lowered onto its contact pose would land on the
    object)."""
    from foci_policies.episode import standoff_waypoints

    goal = Pose.from_rt(np.diag([1.0, -1.0, -1.0]), np.array([0.3, 0.1, 0.05]))  # TCP z pointing down
    above, at = standoff_waypoints(goal, 0.1)
    np.testing.assert_allclose(above.translation, [0.3, 0.1, 0.15], atol=1e-12)
    np.testing.assert_allclose(at.matrix, goal.matrix)
    behind, at = standoff_waypoints(goal, 0.1, np.array([-1.0, 0.0, 0.0]))  # a pull towards the robot
    np.testing.assert_allclose(behind.translation, [0.4, 0.1, 0.05], atol=1e-12)
    np.testing.assert_allclose(behind.rotation, goal.rotation)
