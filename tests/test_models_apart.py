"""A jointed part and what it is jointed to cannot overlap (`foci_policies.models_apart`): a
cabinet estimated a half turn off, its back wall through the drawer's front panel, is turned
back; one estimated right is left as it is. open-drawer's misses at 'cabinet off by 24 cm /
180 deg' (17 of 75 at d7454e7) were such estimates."""

from __future__ import annotations

import numpy as np

from foci_core.geometry.se3 import Pose, axis_angle_to_matrix
from foci_core.types import InteractionKind, SubtaskSpec, TaskSpec
from foci_policies.models_apart import apart_by_their_models, jointed_pairs
from tests.box_meshes import boxes

D, W, H, T = 0.2, 0.15, 0.12, 0.012  # half depth, half width, height, wall
CABINET = boxes(
    ((-D + T / 2, 0, H / 2), (T / 2, W, H / 2)),  # back wall at -x: open at the front (+x)
    ((0, W - T / 2, H / 2), (D, T / 2, H / 2)),
    ((0, -W + T / 2, H / 2), (D, T / 2, H / 2)),
    ((0, 0, T / 2), (D, W - T, T / 2)),
    ((0, 0, H - T / 2), (D, W - T, T / 2)),
)
DRAWER = boxes(((D - T / 2, 0, H / 2), (T / 2, W - T - 0.005, H / 2 - T - 0.005)))  # its front panel, flush


def jointed_task(name: str, part: str, anchor: str, instruction: str) -> TaskSpec:
    """A task of one subtask that moves a jointed part against what it is jointed to."""
    subtask = SubtaskSpec(InteractionKind.OOI, part, anchor, instruction, "open")
    return TaskSpec(name, "test", "none", instruction, (subtask,), (part, anchor), jointed=(part,))


TASK = jointed_task("drawer", "drawer", "cabinet", "pull the drawer open")
MODELS = {"cabinet": CABINET, "drawer": DRAWER}
AT = Pose.from_rt(axis_angle_to_matrix(np.array([0.0, 0.0, 0.3])), [0.1, 0.05, 0.0])


def test_a_cabinet_turned_a_half_is_turned_back_by_its_drawer():
    assert jointed_pairs(TASK) == [("drawer", "cabinet")]
    half = Pose.from_rt(axis_angle_to_matrix(np.array([0.0, 0.0, np.pi])), np.zeros(3))
    turned = apart_by_their_models(TASK, {"cabinet": AT @ half, "drawer": AT}, MODELS.get)
    pose, before, after = turned["cabinet"]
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
        ((pose, before, after),) = apart_by_their_models(TAP, {"base": AT, "handle": AT}, models).values()
        assert before > 0.1 and 0.005 < after <= 0.02
    finally:
        models_apart.APART = loose
