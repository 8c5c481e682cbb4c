"""`turn-tap`: Foci's own FociTurnTap-v1 (plugins/foci_maniskill/articulated.py): turn the
tap's lever handle counter-clockwise."""

from __future__ import annotations

import numpy as np

from foci_core.types import InteractionKind, SubtaskSpec

from ..experts import Mover, matrix, reach_down_and_close, top_down_grasp, turn_in_chords
from ..taskdef import grasp_subtask, maniskill_task

OOI = InteractionKind.OOI


TAP_TURN_BY = np.deg2rad(80.0)  # the expert's turn (success needs 60 deg)
TAP_ARC_STEP = np.deg2rad(10.0)  # arc split into chords: 10 deg at 8.5 cm sags by 0.3 mm


def _turn_about_z(pose: np.ndarray, pivot: np.ndarray, angle: float) -> np.ndarray:
    """`pose` rotated by `angle` about the vertical line through `pivot`."""
    c, s = np.cos(angle), np.sin(angle)
    turn = np.eye(4)
    turn[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    turn[:3, 3] = pivot - turn[:3, :3] @ pivot
    return turn @ pose


def turn_tap(mv: Mover) -> None:
    env = mv.sim.env
    lever = matrix(mv.sim.body_poses()["tap_handle"])  # frame on the axis, +x along the lever
    pivot = lever[:3, 3]
    along = lever[:3, 0]
    grip_at = (lever @ np.append(env.lever_grasp_local, 1.0))[:3]
    # Fingers close across the lever. TCP x along the lever, away from the axis: the turn
    # (counter-clockwise) then unwinds the wrist from its start (q7 = pi/4) through mid-range.
    grasp = top_down_grasp(grip_at, np.cross([0.0, 0.0, 1.0], along), along)
    reach_down_and_close(mv, grasp)
    start = mv.commanded_tcp()
    turn_in_chords(mv, lambda angle: _turn_about_z(start, pivot, angle), TAP_TURN_BY, TAP_ARC_STEP)


TASK = maniskill_task(
    "turn-tap",
    "FociTurnTap-v1",
    "Turn the tap's lever handle counter-clockwise.",
    [
        grasp_subtask("tap_handle", "tap handle", "grasp"),
        SubtaskSpec(OOI, "tap_handle", "tap_base", "turn the tap handle", "open"),
    ],
    objects={"tap_handle": "tap_handle", "tap_base": "tap_base"},
    expert=turn_tap,
    jointed=("tap_handle",),
    # the lever (a bar on a square hub, one colour) looks the same turned over about its length
    symmetries={"tap_handle": "flip-x"},
    scaled_env_id="FociTurnTap-v1",
    env_modules=("foci_maniskill.articulated",),
    grounding_difficulty="hard",
)  # a thin lever, the same turned end for end
