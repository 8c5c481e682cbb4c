"""`either-slot`: Foci's own FociEitherSlot-v1 (plugins/foci_maniskill/two_slots.py): put the
block into either of two identical slots.

The expert grasps the standing block top-down near its top (the fingertips stay above the
walls when it is let down), lifts it and lets it down into one pocket, turned square to the
frame, releasing it just above the table. Which pocket follows the env's `expert_choice` (a
fair coin per seed), so a few demos use both; how high it comes over the pocket (5-9 cm) and
which pair of faces it holds (where the wrist can turn to it) vary with it too.
"""

from __future__ import annotations

import numpy as np

from foci_core.types import InteractionKind, SubtaskSpec

from ..chains import free_then_straight
from ..experts import (
    Mover,
    best_box_axis,
    matrix,
    tcp_for_object,
    top_down_grasp,
    translated,
    yaw_aligned,
)
from ..taskdef import grasp_subtask, maniskill_task

OOI = InteractionKind.OOI
GRIP_BELOW_TOP = 0.012  # the TCP this far below the block's top: the pads hold its top 2 cm
APPROACH, LIFT = 0.08, 0.12  # down onto the grasp from this high above it; lifted this much
DROP = 0.003  # the block's foot this far above the table when the hand lets go
LIFT_AFTER = 0.06  # the open hand rises this much


def either_slot(mv: Mover) -> None:
    from .. import two_slots as ts

    env = mv.sim.env
    choice = float(env.expert_choice)
    block = matrix(mv.sim.body_poses()["block"])
    slots = matrix(mv.sim.body_poses()["slots"])
    x_ref = mv.commanded_tcp()[:3, 0]
    natural = best_box_axis(block[:3, :3], np.cross([0.0, 0, -1], x_ref))
    pairs = [natural, np.cross([0.0, 0, 1], natural)]  # the two pairs of faces to hold
    if (2.0 * choice) % 1.0 >= 0.5:
        pairs.reverse()
    top = block[2, 3] + ts.BLOCK_HALF[2]
    grasps = [top_down_grasp(np.append(block[:2, 3], top - GRIP_BELOW_TOP), c, x_ref) for c in pairs]
    # the first grasp from whose approach the arm can go straight down and up again
    grasp = next(
        (
            g
            for g in grasps
            if free_then_straight(mv, [translated(g, [0, 0, APPROACH]), g, translated(g, [0, 0, LIFT])], closed=False)
        ),
        None,
    )
    if grasp is None:
        grasp = grasps[0]
        mv.move_free(translated(grasp, [0, 0, APPROACH]))
    mv.move(grasp, speed=0.12, settle=3)
    mv.gripper(True)
    mv.sim.mark_subtask_start()
    mv.move(translated(grasp, [0, 0, LIFT]), speed=0.15)

    pocket = ts.slot_centres_local()[0 if choice < 0.5 else 1]
    goal_pos = (slots @ np.append(pocket, 1.0))[:3] + [0, 0, ts.BLOCK_HALF[2] + DROP]
    hover = 0.05 + 0.04 * ((3.0 * choice) % 1.0)

    def tcp_goal() -> np.ndarray:  # from the block's pose in the hand now
        goal = np.eye(4)
        goal[:3, :3] = yaw_aligned(matrix(mv.sim.body_poses()["block"]), slots)
        goal[:3, 3] = goal_pos
        return tcp_for_object(mv, "block", goal)

    down = tcp_goal()
    chain = [translated(down, [0, 0, hover]), down, translated(down, [0, 0, LIFT_AFTER])]
    if not free_then_straight(mv, chain, closed=True):
        mv.move_free(chain[0])
    mv.move(tcp_goal(), speed=0.08, settle=4)
    mv.gripper(False)
    mv.move(translated(mv.commanded_tcp(), [0, 0, LIFT_AFTER]), speed=0.15)


TASK = maniskill_task(
    "either-slot",
    "FociEitherSlot-v1",
    "Put the block into either slot.",
    [grasp_subtask("block", "block"), SubtaskSpec(OOI, "block", "slots", "put the block into a slot", "open")],
    objects={"block": "block", "slots": "slots"},
    expert=either_slot,
    # a square prism; the frame of two pockets, its frame on its floor, the same turned end for end
    symmetries={"block": "square-prism-z", "slots": "flip-z"},
    env_modules=("foci_maniskill.two_slots",),
    grounding_difficulty="easy",
)  # a block and a frame of walls, both large and in plain view
