"""Closed loop: a held object seen again is taken only as a parallel grip lets it move
(`foci_policies.regrounding.as_the_grip_allows`): a pivot about the fingers' closing axis
through the TCP. Wrong fits of a peg half hidden by the fingers (slid 3.4 cm through them, swung
a quarter turn) were taken as moves and the insertion then missed."""

from __future__ import annotations

import numpy as np

from foci_core.geometry.se3 import Pose, axis_angle_to_matrix
from foci_policies.config import FeedbackSettings
from foci_policies.regrounding import as_the_grip_allows

TCP = Pose.from_rt(axis_angle_to_matrix(np.array([np.pi, 0.0, 0.0])), [0.1, 0.0, 0.2])  # pointing down
HELD = TCP @ Pose.from_rt(None, [0.0, 0.0, 0.04])  # the peg's centre 4 cm past the TCP
FEEDBACK = FeedbackSettings()


def pivoted(deg: float, axis=(0.0, 1.0, 0.0)) -> Pose:
    turn = Pose.from_rt(axis_angle_to_matrix(np.radians(deg) * np.asarray(axis)), np.zeros(3))
    return TCP @ turn @ TCP.inv() @ HELD


def test_a_slip_about_the_closing_axis_is_taken_and_a_small_error_is_dropped():
    slip = pivoted(15.0)
    assert np.allclose(as_the_grip_allows(TCP, HELD, slip, FEEDBACK).matrix, slip.matrix, atol=1e-9)
    noisy = Pose.from_rt(slip.rotation, slip.translation + [0.004, 0.0, 0.0])  # 4 mm off the pivot
    taken = as_the_grip_allows(TCP, HELD, noisy, FEEDBACK)
    assert np.allclose(taken.matrix, slip.matrix, atol=1e-9)


def test_fits_no_grip_allows_are_refused():
    slid = TCP @ Pose.from_rt(None, [0.0, 0.0, 0.074])  # 3.4 cm further through the fingers
    assert as_the_grip_allows(TCP, HELD, slid, FEEDBACK) is None
    assert as_the_grip_allows(TCP, HELD, pivoted(88.0), FEEDBACK) is None  # swung a quarter turn
    assert as_the_grip_allows(TCP, HELD, pivoted(20.0, axis=(1.0, 0.0, 0.0)), FEEDBACK) is None  # tipped
