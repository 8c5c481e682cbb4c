"""`lift-peg-upright`: ManiSkill's LiftPegUpright-v1 (as `FociLiftPegUpright-v1`,
plugins/foci_maniskill/lift_peg.py: with a coaster), a peg lying on the table stood on its end.

A reorientation: the peg (24 cm long, 5 cm square, two colours) lies along world x; it must end
standing upright on the coaster beside it (its long axis within 0.08 rad of vertical as
ManiSkill checks it, its centre within 5 mm of its half-length above the coaster and within
2.5 cm of the coaster's centre). The coaster is there because a Foci subtask relates its source
to another object: the peg's path relative to itself is no motion (the training stage says so,
"a label of zero motion"), and LiftPegUpright-v1 has nothing else on the table. ManiSkill's
check reads the peg's XYZ Euler angles, so it also depends on how the peg is rolled about its
length: it counts a peg tilted on end from how it lies (as every reset lays it), not one rolled
a quarter turn first; the peg looks the same either way, but every episode starts it lying the
same way.

The expert grasps the peg top-down on one half, lifts it, turns it about the horizontal axis
across it so that the held half is on top and the fingers point away from the robot, sets it
down on its end on the coaster and backs the open hand out. Which half it takes, how far from
the centre and how high it lifts follow the peg's place (deterministic per seed): the half on
the robot's left or right by the side of the table's centre line it lies on, 2-4.5 cm out (a
horizontal hand reaches no higher than about 20 cm above the table's middle), set on end from
2-4 cm above the coaster. Taking the far half means turning the peg end for end about the
vertical while lifted.
"""

from __future__ import annotations

import numpy as np

from foci_core.types import InteractionKind, SubtaskSpec

from ..experts import Mover, matrix, reach_down_and_close, tcp_for_object, top_down_grasp, translated
from ..taskdef import grasp_subtask, maniskill_task

OOI = InteractionKind.OOI
DROP = 0.002  # the peg's foot this far above the table when the hand lets go


def _about_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    m = np.eye(4)
    m[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    return m


def _turning(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The least rotation taking unit vector `a` to unit vector `b` (not opposite)."""
    v, c = np.cross(a, b), float(a @ b)
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + k + k @ k / (1.0 + c)


def lift_peg_upright(mv: Mover) -> None:
    env = mv.sim.env
    half_len, half_width = float(env.peg_half_length), float(env.peg_half_width)
    peg = matrix(mv.sim.body_poses()["peg"])
    axis = peg[:3, 0] / np.linalg.norm(peg[:3, 0])  # the long axis, along world x as reset
    # variety from the scene: which half (sign) and how far out, how high to lift
    u = float(np.modf(abs(peg[0, 3] * 97.0 + peg[1, 3] * 61.0))[0])  # in [0, 1), fixed by the place
    side = -1.0 if peg[1, 3] > 0.0 else 1.0
    offset = 0.02 + 0.025 * u
    lift_extra = 0.02 + 0.02 * (1.0 - u)
    grip_at = peg[:3, 3] + side * offset * axis
    # TCP x along the peg towards the held end: after the turn it points away from the robot
    grasp = top_down_grasp(grip_at, np.cross([0.0, 0.0, 1.0], axis), side * axis)
    reach_down_and_close(mv, grasp)
    # high enough that the far end clears the table through the turn
    clear = half_len + offset + half_width + 0.03
    up = translated(mv.commanded_tcp(), [0, 0, clear - grip_at[2]])
    mv.move(up, speed=0.12, settle=2)
    held = mv.commanded_tcp()
    if held[:3, 0] @ np.array([1.0, 0.0, 0.0]) < 0:  # fingers would point at the robot: turn about z
        turned = _about_z(np.pi)
        turned[:3, 3] = held[:3, 3] - turned[:3, :3] @ held[:3, 3]
        held = turned @ held
        mv.move_free(held)
    # tilt about the horizontal axis across the peg: the held end comes up, the rest as it is
    now = matrix(mv.sim.body_poses()["peg"])
    up_axis = now[:3, 0] if now[:3, 0] @ (held[:3, 3] - now[:3, 3]) > 0 else -now[:3, 0]
    standing = np.eye(4)
    standing[:3, :3] = _turning(up_axis, np.array([0.0, 0.0, 1.0])) @ now[:3, :3]
    from ..lift_peg import COASTER_HALF_HEIGHT  # here: that module loads SAPIEN

    coaster = matrix(mv.sim.body_poses()["coaster"])
    top = 2 * COASTER_HALF_HEIGHT
    standing[:3, 3] = [coaster[0, 3], coaster[1, 3], top + half_len + DROP + lift_extra]
    hover = tcp_for_object(mv, "peg", standing)
    mv.move_free(hover, settle=3)
    mv.move(translated(hover, [0, 0, -lift_extra]), speed=0.06, settle=4)
    mv.gripper(False)
    back = mv.commanded_tcp()
    mv.move(translated(back, -0.08 * back[:3, 2]), speed=0.08, settle=2)  # out along the fingers
    mv.move(translated(mv.commanded_tcp(), [0, 0, 0.05]), speed=0.1, settle=2)


TASK = maniskill_task(
    "lift-peg-upright",
    "FociLiftPegUpright-v1",
    "Stand the peg lying on the table upright on the coaster.",
    [
        grasp_subtask("peg", "peg"),
        # the peg's path relative to the coaster: lifted, turned on end, set down on it
        SubtaskSpec(OOI, "peg", "coaster", "stand the peg upright on the coaster", "open"),
    ],
    objects={"peg": "peg", "coaster": "coaster"},
    expert=lift_peg_upright,
    env_modules=("foci_maniskill.lift_peg",),
    # a two-colour square prism: turning it a quarter about its length changes nothing seen;
    # the coaster is a plain square plate, the same after a quarter turn or a flip
    symmetries={"peg": "quarter-turns-x", "coaster": "square-prism-z"},
)
