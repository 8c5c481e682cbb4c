"""`crank-turn`: Foci's own FociCrankTurn-v1 (plugins/foci_maniskill/crank.py): turn a crank one
full turn about its axle by its knob, which spins freely on the arm."""

from __future__ import annotations

import numpy as np

from foci_core.types import InteractionKind, SubtaskSpec

from ..experts import Mover, matrix, reach_down_and_close, top_down_grasp, turn_in_chords
from ..motion import best_box_axis
from ..taskdef import grasp_subtask, maniskill_task

OOI = InteractionKind.OOI


def _carried_round(pose: np.ndarray, pivot: np.ndarray, angle: float) -> np.ndarray:
    """`pose`'s position turned by `angle` about the vertical line through `pivot`, its
    orientation kept: the hand holds the knob, which spins on the arm as the arm goes round."""
    c, s = np.cos(angle), np.sin(angle)
    out = np.array(pose, float)
    out[:3, 3] = pivot + np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]) @ (pose[:3, 3] - pivot)
    return out


def turn_crank(mv: Mover) -> None:
    env = mv.sim.env
    poses = mv.sim.body_poses()
    knob = matrix(poses["crank_knob"])
    pivot = matrix(poses["crank_base"])[:3, 3]
    grip_at = (knob @ np.append(env.knob_grasp_local, 1.0))[:3]
    # Fingers close across a pair of the post's faces: the pair nearest the hand's own closing
    # axis, or (per seed) the other pair, the wrist turned a quarter further.
    closing = best_box_axis(knob[:3, :3], mv.commanded_tcp()[:3, 1])
    if env.expert_flip_fingers:
        closing = np.cross([0.0, 0.0, 1.0], closing)
    grasp = top_down_grasp(grip_at, closing, mv.commanded_tcp()[:3, 0])
    reach_down_and_close(mv, grasp, approach_height=env.expert_approach_height)
    start = mv.commanded_tcp()
    turn_in_chords(mv, lambda angle: _carried_round(start, pivot, angle), env.expert_turn, env.expert_arc_step)


TASK = maniskill_task(
    "crank-turn",
    "FociCrankTurn-v1",
    "Turn the crank one full turn by its knob.",
    [
        grasp_subtask("crank_knob", "crank's knob", "grasp"),
        # The turn is learnt in the arm's frame as it was when the turn began: there the knob
        # starts at the arm's end and goes round the axle alike on every seed, wherever the
        # arm pointed. In the base's frame the circle starts wherever the arm was left, which
        # one demo cannot teach.
        SubtaskSpec(OOI, "crank_knob", "crank_arm", "turn the crank one full turn", "open", touches=("crank_base",)),
    ],
    objects={"crank_knob": "crank_knob", "crank_base": "crank_base", "crank_arm": "crank_arm"},
    expert=turn_crank,
    jointed=("crank_knob",),
    # the knob is a square post of one colour with its frame at its foot: the same after a quarter
    # turn about its length (turned over about its foot it would stand under the arm); the arm (a
    # hub and a bar, one colour) the same turned over about its length; the base (a square foot
    # under a square column) the same after a quarter turn about z
    symmetries={"crank_knob": "quarter-turns-z", "crank_arm": "flip-x", "crank_base": "quarter-turns-z"},
    # from the front right: from the front, the hand's start pose hides a knob on the arm's far side
    camera=((0.35, -0.6, 0.6), (-0.08, -0.1, 0.06)),
    scaled_env_id="FociCrankTurn-v1",
    env_modules=("foci_maniskill.crank",),
    grounding_difficulty="hard",
)  # a small, symmetric knob: the circle is grounded on it
