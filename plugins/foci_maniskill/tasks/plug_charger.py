"""`plug-charger`: ManiSkill's PlugCharger-v1, the charger into the wall receptacle."""

from __future__ import annotations

import numpy as np

from foci_core.geometry.se3 import Pose
from foci_core.types import InteractionKind, SubtaskSpec

from ..experts import Mover, grasp_and_lift, matrix, servo, shift_with_object, tcp_for_object, top_down_grasp
from ..taskdef import grasp_subtask, maniskill_task

OOI = InteractionKind.OOI


def plug_charger(mv: Mover) -> None:
    env = mv.sim.env
    charger = matrix(mv.sim.body_poses()["charger"])
    base_half = np.asarray(env._base_size, float)
    # Grasp the base's middle from above, a little high so the fingertips clear the table;
    # the TCP x axis points back from the plug, keeping the wrist camera away from the wall.
    centre = (charger @ np.array([-base_half[0], 0.0, 0.0, 1.0]))[:3] + [0, 0, 0.004]
    grasp_and_lift(mv, top_down_grasp(centre, charger[:3, 1], -charger[:3, 0]), lift=0.1)
    goal = matrix(Pose.from_pos_quat(env.goal_pose.p[0].numpy(), env.goal_pose.q[0].numpy(), "wxyz"))
    back = np.eye(4)
    back[0, 3] = -0.03  # pins 3 cm in front of the receptacle
    pre = goal @ back
    mv.move_free(tcp_for_object(mv, "charger", pre))
    servo(mv, "charger", pre, iterations=4)
    near = np.eye(4)
    near[0, 3] = -0.008  # pin tips at the slots' mouth
    shift_with_object(mv, "charger", pre, goal @ near, speed=0.03)
    servo(mv, "charger", goal @ near, iterations=3)
    shift_with_object(mv, "charger", goal @ near, goal, speed=0.02)
    servo(mv, "charger", goal, iterations=3)


TASK = maniskill_task(
    "plug-charger",
    "PlugCharger-v1",
    "Plug the charger into the wall receptacle.",
    [
        grasp_subtask("charger", "charger"),
        SubtaskSpec(OOI, "charger", "receptacle", "plug the charger into the receptacle", "none"),
    ],
    objects={"charger": "charger", "receptacle": "receptacle"},
    expert=plug_charger,
    robot_uid="panda_wristcam",
    # the receptacle is a plate whose two slots go through it: turned front to back about its
    # centre it looks the same, so its frame is there and its symmetry the box's half turns
    # (a camera cannot tell the faces apart; the frame nearest the world's axes is the one used)
    symmetries={"charger": "flip-x", "receptacle": "box"},
    frames={"receptacle": "centre"},
    camera=((0.0, 0.65, 0.7), (-0.05, 0.0, 0.05)),  # from the side: from the front the wall hides the charger
    scaled_env_id="FociScaledPlugCharger-v1",
    env_modules=("foci_maniskill.scaled",),
    grounding_difficulty="hard",
)  # a small charger with thin prongs, partly hidden by the wall
