"""Where a pushing subtask's contact is found in a demo's track of the pushed object (no simulator)."""

from __future__ import annotations

import numpy as np

from foci_core.se3 import Pose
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
