"""`shape-sort`: Foci's FociShapeSort-v1 (plugins/foci_maniskill/shape_sorter.py): put the cross-shaped
piece through the matching hole of the sorter box.

Hard to ground: the piece is small and thin-armed, of one colour, and looks the same turned a
quarter about the vertical, while the hole lets it through only turned within about 7 degrees
of its own.

The expert takes the piece top-down in one of two ways, chosen by where it lies
(deterministic per seed): across one arm, the fingers either side of it 2.3 cm out from the
centre, or across the whole piece, the fingers on the ends of one bar. It carries the piece above
the cross hole, turned to the hole's nearest quarter turn, corrects for how the piece sits in
the hand, lowers it 4 mm into the hole (the fingertips stay 5 mm above the lid) and lets go: the piece
drops into the box.
"""

from __future__ import annotations

import numpy as np

from foci_core.types import InteractionKind, SubtaskSpec

from ..experts import Mover, grasp_and_lift, matrix, servo, tcp_for_object, top_down_grasp, translated, yaw_aligned
from ..taskdef import grasp_subtask, maniskill_task

OOI = InteractionKind.OOI
# The Panda's fingertips reach 9.5 mm past its TCP. Gripped 6 mm below its top and let go 4 mm
# into the hole, the piece leaves the tips 5 mm above the lid: a release a planner can reach
# (one nearer the lid has the fingers in it), and the hole still guides the piece in.
GRIP_BELOW_TOP = 0.006  # the TCP this far below the piece's top when it closes
ACROSS_ARM_AT = 0.023  # across one arm: this far out from the centre (the pads clear the other bar)
HOVER = 0.015  # the piece's bottom this far above the lid before it goes in
INTO_HOLE = 0.004  # and lowered this far below the lid's top before the hand lets go


def shape_sort(mv: Mover) -> None:
    env = mv.sim.env
    from ..shape_sorter import PIECE_HALF_THICKNESS

    piece = matrix(mv.sim.body_poses()["cross"])
    sorter = matrix(mv.sim.body_poses()["sorter"])
    x_ref = mv.commanded_tcp()[:3, 0]
    u = float(np.modf(abs(piece[0, 3] * 113.0 + piece[1, 3] * 89.0))[0])
    # the arm pointing most towards the robot's right (-y) or the one after it, by the seed
    arms = [piece[:3, 0], piece[:3, 1], -piece[:3, 0], -piece[:3, 1]]
    arm = sorted(arms, key=lambda a: float(a[1]))[0 if u < 0.5 else 1]
    top = piece[:3, 3] + [0, 0, PIECE_HALF_THICKNESS - GRIP_BELOW_TOP]
    if u < 0.5:  # across one arm, 2.3 cm out
        grasp = top_down_grasp(top + ACROSS_ARM_AT * arm, np.cross([0.0, 0.0, 1.0], arm), x_ref)
    else:  # across the whole piece, on the ends of one bar
        grasp = top_down_grasp(top, arm, x_ref)
    grasp_and_lift(mv, grasp, approach_height=0.06, lift=0.08)
    hole = (sorter @ np.append(env.cross_hole_local, 1.0))[:3]
    held = matrix(mv.sim.body_poses()["cross"])
    goal = np.eye(4)
    goal[:3, :3] = yaw_aligned(held, sorter)
    goal[:3, 3] = hole + [0, 0, PIECE_HALF_THICKNESS + HOVER]
    mv.move_free(translated(tcp_for_object(mv, "cross", goal), [0, 0, 0.04]))
    mv.move(tcp_for_object(mv, "cross", goal), speed=0.08, settle=3)
    servo(mv, "cross", goal, iterations=3)  # the piece turns and slips in the fingers
    mv.move(translated(mv.commanded_tcp(), [0, 0, -(HOVER + INTO_HOLE)]), speed=0.04, settle=4)
    mv.gripper(False)
    mv.move(translated(mv.commanded_tcp(), [0, 0, 0.06]), speed=0.12, settle=4)


TASK = maniskill_task(
    "shape-sort",
    "FociShapeSort-v1",
    "Put the cross-shaped piece through the matching hole of the sorter box.",
    [
        grasp_subtask("cross", "cross-shaped piece"),
        SubtaskSpec(OOI, "cross", "sorter", "put the cross through the cross-shaped hole", "open"),
    ],
    objects={"cross": "piece", "sorter": "sorter"},
    expert=shape_sort,
    # a plus sign of one colour: the same a quarter turn about its vertical, or turned over
    symmetries={"cross": "square-prism-z"},
    env_modules=("foci_maniskill.shape_sorter",),
    grounding_difficulty="hard",
)
