"""`peg-insertion`: ManiSkill's PegInsertionSide-v1, the peg sideways into the box's hole."""

from __future__ import annotations

import numpy as np

from foci_core.geometry.se3 import Pose
from foci_core.types import InteractionKind, SubtaskSpec

from ..experts import Mover, grasp_and_lift, matrix, servo, tcp_for_object, top_down_grasp
from ..taskdef import grasp_subtask, maniskill_task

OOI = InteractionKind.OOI
# The box is as deep as the peg is long; the check wants the head at most 1.5 cm short of the
# hole's centre, so the peg goes in half its length and the hand ends up near the box's face. A
# grasp 6 cm behind the middle with the head stopped at the centre leaves the hand and wrist a
# median 1.8 cm clear of the face over 30 seeds; the earlier 4 cm and 2 cm past the centre
# pressed the arm on the box in 30 of 30 (benchmarks/peg_clearance.py).
GRASP_BEHIND = 0.06
HEAD_PAST_CENTRE = 0.0


def peg_insertion(mv: Mover) -> None:
    env = mv.sim.env
    half_len = float(env.peg_half_sizes[0, 0])
    peg = matrix(mv.sim.body_poses()["peg"])
    # The TCP's x axis points to the tail, which keeps the wrist camera (on the hand's +x side)
    # away from the box.
    center = peg[:3, 3] - peg[:3, 0] * GRASP_BEHIND
    grasp_and_lift(mv, top_down_grasp(center, peg[:3, 1], -peg[:3, 0]), lift=0.1)
    goal = matrix(Pose.from_pos_quat(env.goal_pose.p[0].numpy(), env.goal_pose.q[0].numpy(), "wxyz"))
    back = np.eye(4)
    back[0, 3] = -(half_len + 0.015)  # peg head 1.5 cm in front of the hole's entry
    pre = goal @ back
    mv.move_free(tcp_for_object(mv, "peg", pre))
    servo(mv, "peg", pre, iterations=3)
    # Push in 5 mm steps, each corrected by the peg's measured pose: a lateral error of the
    # hole's 3 mm clearance jams the head on the rim, and the arm drifts by that much under
    # contact; correcting as it goes keeps the head centred.
    for x in np.arange(back[0, 3] + 0.005, HEAD_PAST_CENTRE + 1e-9, 0.005):
        step = np.eye(4)
        step[0, 3] = x
        servo(mv, "peg", goal @ step, iterations=1)
    push = np.eye(4)
    push[0, 3] = HEAD_PAST_CENTRE
    servo(mv, "peg", goal @ push, iterations=2)  # friction in the hole holds the peg back


TASK = maniskill_task(
    "peg-insertion",
    "PegInsertionSide-v1",
    "Insert the peg sideways into the hole of the box.",
    [grasp_subtask("peg", "peg"), SubtaskSpec(OOI, "peg", "box", "insert the peg into the hole", "none")],
    objects={"peg": "peg", "box": "box"},
    expert=peg_insertion,
    robot_uid="panda_wristcam",
    # the peg's head and tail differ in colour; its square section turns by quarters
    symmetries={"peg": "quarter-turns-x"},
    # from the front right, facing the hole's mouth: the box is a cube and only its hole tells
    # one of its turns from another; seen from the front the mouth was edge-on
    camera=((0.55, -0.45, 0.55), (-0.02, 0.1, 0.08)),
    # each episode draws the hole's place in the box and the peg's length anew, and the box's
    # depth is the peg's length: the insertion relates the peg's middle to the hole's mouth,
    # found on each episode's models, so the grasp near the middle stays as far from the box
    # face as in the demo and the head goes as deep past the hole's centre
    frames={"box": "hole-entry-x", "peg": "centre"},
    scaled_env_id="FociScaledPegInsertionSide-v1",
    env_modules=("foci_maniskill.scaled",),
    grounding_difficulty="hard",
)  # a thin peg into a small hole, the box telling its turns only by the hole
