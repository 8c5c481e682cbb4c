"""A jointed part and what it is jointed to cannot overlap (`foci_policies.models_apart`): a
cabinet estimated a half turn off, its back wall through the drawer's front panel, is turned
back; one estimated right is left as it is. open-drawer's misses at 'cabinet off by 24 cm /
180 deg' (17 of 75 at d7454e7) were such estimates."""

from __future__ import annotations

import numpy as np

from foci_core.geometry.frames import box_turns
from foci_core.geometry.se3 import Pose, axis_angle_to_matrix
from foci_core.types import InteractionKind, Joint, Mesh, SubtaskSpec, TaskSpec
from foci_policies.models_apart import apart_by_their_models
from tests.box_meshes import boxes, open_box

D, W, H, T = 0.2, 0.15, 0.12, 0.012  # half depth, half width, height, wall
CABINET = open_box(D, W, H, T)
DRAWER = boxes(((D - T / 2, 0, H / 2), (T / 2, W - T - 0.005, H / 2 - T - 0.005)))  # its front panel, flush


def jointed_task(name: str, part: str, anchor: str, instruction: str) -> TaskSpec:
    """A task of one subtask that moves a jointed part against what it is jointed to."""
    subtask = SubtaskSpec(InteractionKind.OOI, part, anchor, instruction, "open")
    return TaskSpec(name, "test", "none", instruction, (subtask,), (part, anchor), jointed=(part,))


TASK = jointed_task("drawer", "drawer", "cabinet", "pull the drawer open")
MODELS = {"cabinet": CABINET, "drawer": DRAWER}
AT = Pose.from_rt(axis_angle_to_matrix(np.array([0.0, 0.0, 0.3])), [0.1, 0.05, 0.0])


def test_a_cabinet_turned_a_half_is_turned_back_by_its_drawer():
    assert TASK.jointed_pairs() == [("drawer", "cabinet")]
    half = Pose.from_rt(axis_angle_to_matrix(np.array([0.0, 0.0, np.pi])), np.zeros(3))
    turned = apart_by_their_models(TASK, {"cabinet": AT @ half, "drawer": AT}, MODELS.get)
    pose, before, after, rule = turned["cabinet"]
    assert rule == "overlap"
    assert before > 0.5 and after == 0.0
    assert np.allclose(pose.matrix, AT.matrix, atol=1e-9)


def test_a_cabinet_estimated_right_is_kept():
    assert apart_by_their_models(TASK, {"cabinet": AT, "drawer": AT}, MODELS.get) == {}


# A tap: a column with a raised lip at one side, and a handle lying on the lip with its stem set
# into the column's top. They overlap in every turn (the stem), so no turn leaves them apart.
TAP_BASE = boxes(((0, 0, 0.05), (0.03, 0.03, 0.05)), ((0.02, 0, 0.11), (0.01, 0.03, 0.01)))
HANDLE = boxes(((0.02, 0, 0.115), (0.012, 0.02, 0.006)), ((0.02, 0, 0.1035), (0.002, 0.002, 0.0055)))
TAP = jointed_task("tap", "handle", "base", "turn the tap")


def test_a_handle_set_into_its_base_does_not_turn_the_base():
    """turn-tap's base was turned a half turn round by its handle in 54 of 75 episodes at e823310
    (28.0 against 100.0), when a turn that only lessened the overlap was taken."""
    models = {"base": TAP_BASE, "handle": HANDLE}.get
    assert apart_by_their_models(TAP, {"base": AT, "handle": AT}, models) == {}
    # the case it guards: the half turn lessens the overlap to about one per cent, not to nothing
    from foci_policies import models_apart

    loose = models_apart.APART
    try:
        models_apart.APART = models_apart.OVERLAP
        ((pose, before, after, _),) = apart_by_their_models(TAP, {"base": AT, "handle": AT}, models).values()
        assert before > 0.1 and 0.005 < after <= 0.02
    finally:
        models_apart.APART = loose


# The same tap as its articulated model gives it: the handle in its own frame, at its hinge on the
# lip, which turns about the vertical (a joint's x axis laid on +z).
UP = axis_angle_to_matrix(np.array([0.0, -np.pi / 2, 0.0]))
HINGE = Joint("base", "revolute", Pose.from_rt(UP, [0.02, 0.0, 0.11]), Pose.from_rt(UP, np.zeros(3)), (-1.0, 2.0))
HANDLE_ON_HINGE = Mesh(HANDLE.vertices - [0.02, 0.0, 0.11], HANDLE.faces, joint=HINGE)


def test_a_base_turned_round_is_turned_back_onto_its_handles_hinge():
    """A half turn of the base about its box's centre moves the hinge 4 cm; the handle, estimated
    on the hinge, puts it back, where the overlap of the two, over 1 % either way, cannot."""
    models = {"base": TAP_BASE, "handle": HANDLE_ON_HINGE}.get
    half = box_turns(TAP_BASE)[0]
    handle = AT @ HINGE.child_in_parent(0.4)
    assert apart_by_their_models(TAP, {"base": AT, "handle": handle}, models) == {}
    ((pose, before, after, rule),) = apart_by_their_models(TAP, {"base": AT @ half, "handle": handle}, models).values()
    assert rule == "joint" and before > 0.03 and after < 1e-3
    assert np.allclose(pose.matrix, AT.matrix, atol=1e-9)
    value, metres, radians = HINGE.nearest(AT.inv() @ handle)
    assert abs(value - 0.4) < 1e-3 and metres < 1e-6 and radians < 1e-3
