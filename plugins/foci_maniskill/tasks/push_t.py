"""`push-t`: Foci's FociPushT-v1 (plugins/foci_maniskill/push_t.py: ManiSkill's PushT-v1 with the
Panda's gripper), the T pushed along its stem until it covers the goal T drawn on the table.

The open hand pushes with both fingertips on the back of the T's bar, one either side of the
T's centre line: two contacts 8 cm apart keep the T from turning, as a single point would not.
What is pushed where matters: pressed off its centre line the T turns out of its goal.

The expert pushes most of the way in one stroke, then, from the T's pose at rest, what is left
(the hand lags its command while it pushes), until the T is within 3 mm of the goal
(a push of a millimetre or two from rest overshoots: the T, once moving, needs less force than
the hand held it with). How far behind the bar it lowers the hand and how
fast it pushes follow the T's place (deterministic per seed).
"""

from __future__ import annotations

import numpy as np

from foci_core.types import GRIPPER, InteractionKind, SubtaskSpec

from ..experts import Mover, matrix, top_down_grasp, translated
from ..taskdef import maniskill_task

BAR_BACK = 0.0625  # the bar's back face, this far behind the T's origin along its stem (-y)
PAD_HALF_WIDTH = 0.011  # a Panda fingertip's half width along the push (TCP x)
PUSH_HEIGHT = 0.016  # TCP above the table while pushing: fingertips clear of it, on the T's side
SHORT_OF_GOAL = 0.05  # the first stroke stops this far short
SERVO_PUSHES, SERVO_TOLERANCE = 3, 0.003  # then pushes of what is left, until within 3 mm


def push_t(mv: Mover) -> None:
    env = mv.sim.env
    tee = matrix(mv.sim.body_poses()["tee"])
    goal = np.asarray(env.goal_xy, float)  # privileged, as experts may be
    stem = tee[:3, 1] / np.linalg.norm(tee[:3, 1])  # the push direction: along the stem
    u = float(np.modf(abs(tee[0, 3] * 131.0 + tee[1, 3] * 71.0))[0])
    gap = 0.015 + 0.02 * u  # how far behind the bar the hand comes down
    # closing axis along the bar: the open fingers straddle the T's centre line
    start = top_down_grasp(tee[:3, 3], tee[:3, 0], stem)
    contact = tee[:3, 3] - (BAR_BACK + PAD_HALF_WIDTH) * stem
    start[:3, 3] = contact - gap * stem
    start[2, 3] = PUSH_HEIGHT
    # turn the hand about the vertical where it is first: the wrist takes the turn, and the free
    # move then keeps the arm's usual elbow-up posture (the least joint travel to the start
    # pose would swing the shoulder instead, where the arm pushes weakly)
    here = mv.commanded_tcp()
    turned = start.copy()
    turned[:3, 3] = here[:3, 3]
    mv.move(turned, settle=1)
    mv.move_free(translated(start, [0, 0, 0.08]), closed=False)
    mv.move(start, speed=0.1, settle=3)
    # towards the goal's centre (a degree or so off the stem where the T starts to one side):
    # the fingertips hold the T by friction, so it follows them sideways too
    line = np.append(goal - tee[:2, 3], 0.0)
    length = float(np.linalg.norm(line))
    first = (length + gap - SHORT_OF_GOAL) * line / length
    mv.move(translated(mv.commanded_tcp(), first), speed=0.06 + 0.03 * u, settle=20)
    # the hand lags its command by what holds the T against the table's friction: add what is
    # left to the command, from the T at rest, until it is there
    for _ in range(SERVO_PUSHES):
        tee = matrix(mv.sim.body_poses()["tee"])
        rest = np.append(goal - tee[:2, 3], 0.0)
        if float(rest @ stem) < SERVO_TOLERANCE:
            break
        mv.move(translated(mv.commanded_tcp(), rest), speed=0.04, settle=20)
    # let go of the push by backing off the lag (the hand would spring on into the T) and stay
    # at the bar: the demo's last view then shows the pusher at its contact, from which the
    # T's motion between the demo's two views is recovered (`carry_pushed`); a hand lifted
    # away before that view would put the contact where the hand was that far from the T
    lag = float((mv.commanded_tcp()[:3, 3] - matrix(mv.sim.tcp_pose())[:3, 3]) @ stem)
    mv.move(translated(mv.commanded_tcp(), -max(lag, 0.0) * stem), speed=0.05, settle=4)


TASK = maniskill_task(
    "push-t",
    "FociPushT-v1",
    "Push the T along its stem until it covers the goal T on the table.",
    [
        SubtaskSpec(
            InteractionKind.GOI, GRIPPER, "tee", "push the T into the goal T", "none", moves="tee", goal="goal_tee"
        )
    ],
    objects={"tee": "tee", "goal_tee": "goal_tee"},
    expert=push_t,
    markers=("goal_tee",),
    env_modules=("foci_maniskill.push_t",),
)
