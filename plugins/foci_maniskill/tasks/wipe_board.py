"""`wipe-board`: Foci's own FociWipeBoard-v1 (plugins/foci_maniskill/wipe_board.py): wipe the
whole top of a board with a sponge, out along one lane and back along the other.

The path is the task: the wipe ends beside where it began, so its last pose says nothing of
the board it has to cover. The expert takes the sponge top-down across its short side, turns
it square with the board (the nearer of the two ways round), sets it on the board at one
corner, wipes the lane along the board, steps across to the other lane, wipes back, and lets
go. Which lane it starts on, from which end, how fast it wipes and how high it comes down on the
sponge follow the seed (`FociWipeBoard-v1`'s `expert_*`).
"""

from __future__ import annotations

import numpy as np

from foci_core.types import InteractionKind, SubtaskSpec

from ..experts import Mover, grasp_and_lift, matrix, tcp_for_object, top_down_grasp, translated, yaw_aligned
from ..taskdef import grasp_subtask, maniskill_task

OOI = InteractionKind.OOI
GRIP_BELOW_TOP = 0.012  # the TCP this far below the sponge's top: the fingertips 8 mm above the board
PRESS = 0.001  # the sponge's underside this far into the board's top while it wipes


def wipe_board(mv: Mover) -> None:
    from ..wipe_board import BOARD_HALF, SPONGE_HALF

    env = mv.sim.env
    poses = mv.sim.body_poses()
    sponge, board = matrix(poses["sponge"]), matrix(poses["board"])
    top = sponge[:3, 3] + [0, 0, SPONGE_HALF[2] - GRIP_BELOW_TOP]
    grasp = top_down_grasp(top, sponge[:3, 0], mv.commanded_tcp()[:3, 0])
    grasp_and_lift(mv, grasp, approach_height=env.expert_approach_height, lift=0.08)

    held = matrix(mv.sim.body_poses()["sponge"])
    turned = yaw_aligned(held, board)  # the sponge's faces square with the board's, nearest way
    # the stroke runs along the board's x with the sponge's short side (its own x) along it: a
    # quarter-turn alignment may have put the long side there, then turn a quarter more
    if abs(float(turned[:3, 0] @ board[:3, 0])) < 0.5:
        quarter = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
        turned = quarter @ turned
    along = BOARD_HALF[0] - SPONGE_HALF[0]  # each stroke's ends: the sponge's edge on the board's
    across = BOARD_HALF[1] - SPONGE_HALF[1]  # each lane: the sponge's side on the board's edge
    lane, end = env.expert_first_lane, env.expert_from_end
    height = BOARD_HALF[2] + SPONGE_HALF[2] - PRESS
    corners = [(end * -along, lane * across), (end * along, lane * across)]
    corners += [(end * along, -lane * across), (end * -along, -lane * across)]

    def sponge_at(x: float, y: float) -> np.ndarray:
        goal = np.eye(4)
        goal[:3, :3] = turned
        goal[:3, 3] = (board @ np.array([x, y, height, 1.0]))[:3]
        return goal

    first = tcp_for_object(mv, "sponge", sponge_at(*corners[0]))
    mv.move_free(translated(first, [0, 0, 0.05]))
    mv.move(first, speed=0.06, settle=3)
    offset = np.linalg.inv(sponge_at(*corners[0])) @ first  # the sponge in the hand, as set down
    for x, y in corners[1:]:
        mv.move(sponge_at(x, y) @ offset, speed=env.expert_speed, settle=1)
    mv.move(mv.commanded_tcp(), settle=3)
    mv.gripper(False)
    mv.move(translated(mv.commanded_tcp(), [0, 0, 0.06]), speed=0.12)


TASK = maniskill_task(
    "wipe-board",
    "FociWipeBoard-v1",
    "Wipe the whole top of the board with the sponge.",
    [
        grasp_subtask("sponge", "sponge"),
        SubtaskSpec(OOI, "sponge", "board", "wipe the board with the sponge", "open"),
    ],
    objects={"sponge": "sponge", "board": "board"},
    expert=wipe_board,
    # both are plain boxes of one colour: the same turned a half turn about any of their axes
    symmetries={"sponge": "box", "board": "box"},
    env_modules=("foci_maniskill.wipe_board",),
    grounding_difficulty="easy",
)  # two boxes of their own colours, the board 16 x 12 cm
