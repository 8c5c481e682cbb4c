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


def _box(half, centre=(0.0, 0.0, 0.0)):
    from foci_core.types import Mesh

    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * half + centre
    faces = []
    for axis in range(3):
        for side in (0, 1):
            quad = [i for i in range(8) if (i >> (2 - axis)) & 1 == side]
            a, b, c, d = quad
            faces += [[a, b, d], [a, d, c]]
    return Mesh(corners, np.array(faces))


def test_a_held_peg_fitted_end_for_end_is_taken_as_its_twin_nearest_the_belief():
    """A peg's ends differ only by colour, which the fingers may hide: a fit that swaps them is
    the same surface, and a grip cannot swap them, so the twin nearest the belief is taken."""
    from foci_policies.shape_twins import shape_twins, twin_nearest

    peg = _box(np.array([0.05, 0.01, 0.01]))
    assert len(shape_twins(peg)) == 7  # a square prism's turns: about its axis, and end for end
    slip = pivoted(15.0)
    swapped = slip @ Pose.from_rt(axis_angle_to_matrix(np.array([0.0, 0.0, np.pi])), np.zeros(3))
    assert as_the_grip_allows(TCP, HELD, swapped, FEEDBACK) is None  # as fitted: swung round
    taken = as_the_grip_allows(TCP, HELD, twin_nearest(swapped, HELD, peg), FEEDBACK)
    assert taken is not None and np.allclose(taken.matrix, slip.matrix, atol=1e-9)
    # a peg with a head of another shape has no such twin: its ends are told apart by the fit
    headed = _box(np.array([0.05, 0.01, 0.01]))
    headed.vertices[headed.vertices[:, 0] > 0, 1:] *= 1.5
    twins = shape_twins(headed)
    assert len(twins) == 3 and all(t[0, 0] == 1.0 for t in twins)  # quarter turns about its axis only
    kept = twin_nearest(swapped, HELD, headed)
    assert kept.rotation[:, 0] @ HELD.rotation[:, 0] < -0.9  # its head still where the fit put it
    assert as_the_grip_allows(TCP, HELD, kept, FEEDBACK) is None


def test_along_a_long_objects_length_a_fit_may_slide_and_only_its_turn_is_taken():
    """The fingers hide a peg's middle: its visible ends leave its place along its length open
    (a fit 2 cm off there, its turn right to 0.1 degree, on peg-insertion under a slip), while
    across its length the grip pins it down."""
    from foci_policies.regrounding import long_axis

    peg = _box(np.array([0.1, 0.017, 0.02]))  # its length along its own x
    axis = long_axis(peg)
    assert np.allclose(axis, [1.0, 0.0, 0.0]) and long_axis(_box(np.array([0.02, 0.02, 0.021]))) is None
    slip = pivoted(12.0)
    along = slip @ Pose.from_rt(None, [0.03, 0.0, 0.0])  # 3 cm further along its length
    across = slip @ Pose.from_rt(None, [0.0, 0.0, 0.03])  # 3 cm through the fingers' depth
    assert as_the_grip_allows(TCP, HELD, along, FEEDBACK) is None  # without the axis: refused
    taken = as_the_grip_allows(TCP, HELD, along, FEEDBACK, axis)
    assert taken is not None and np.allclose(taken.matrix, slip.matrix, atol=1e-9)  # the pivot, not the slide
    assert as_the_grip_allows(TCP, HELD, across, FEEDBACK, axis) is None
    far = slip @ Pose.from_rt(None, [0.08, 0.0, 0.0])
    assert as_the_grip_allows(TCP, HELD, far, FEEDBACK, axis) is None  # past grasp_slide_m
