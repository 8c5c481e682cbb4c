"""`ring-on-hook`: Foci's own FociRingOnHook-v1 (plugins/foci_maniskill/ring_hook.py): hang the
ring on the hook's arm, over its upturned tip, along the arm, then down.

The expert grasps one of the two ring bars that run most nearly along the arm, top-down and a
little off the bar's middle; stood up, the ring then hangs beside the hand, its side bar in the
fingers below its centre, the hand pointing along the arm towards the post. It carries the ring
(free path) to beyond the tip, held high enough that the hole clears the tip and the arm; goes
along the arm to near the tip; goes down until the ring's top bar is just above the arm; lets
go, backs the open hand out past the tip and lifts it. Varied per seed (the env's
`expert_choice`): which of the two bars it takes (the ring beside the hand on its left or its
right), how far beyond the tip it comes in (4-7 cm) and how high over the tip (+-4 mm).
"""

from __future__ import annotations

import numpy as np

from foci_core.types import InteractionKind, SubtaskSpec

from ..chains import chain_start, move_free_to
from ..experts import (
    Mover,
    matrix,
    reach_down_and_close,
    servo,
    tcp_for_object,
    top_down_grasp,
    translated,
)
from ..taskdef import grasp_subtask, maniskill_task

OOI = InteractionKind.OOI

GRIP_HEIGHT = 0.012  # TCP above the table at the grasp: the fingertips (9.5 mm below) clear it
GRIP_BELOW_CENTRE = 0.02  # along the side bar, below the ring's centre once it stands
LET_GO_ABOVE = 0.003  # the top bar's inner face this far above the arm when the hand opens


def _hook_point(hook: np.ndarray, local) -> np.ndarray:
    return (hook @ np.append(np.asarray(local, float), 1.0))[:3]


def _ring_goals(hook: np.ndarray, choice: float, rot: np.ndarray) -> list[np.ndarray]:
    """The ring's poses, rotation `rot`: beyond the tip and high, in over the arm, let down."""
    from .. import ring_hook as rh

    h, a = rh.HOOK_ARM_HEIGHT, rh.HOOK_ARM_HALF
    over = (h - a + h + a + rh.HOOK_TIP_RISE) / 2 + (choice - 0.5) * 0.008  # hole's middle
    beyond = rh.HOOK_ARM_LENGTH + 0.04 + 0.03 * ((3.0 * choice) % 1.0)
    hang = rh.hanging_center_local()
    points = [(beyond, 0.0, over), (hang[0], 0.0, over), (hang[0], 0.0, hang[2] + LET_GO_ABOVE)]
    out = []
    for p in points:
        m = np.eye(4)
        m[:3, :3] = rot
        m[:3, 3] = _hook_point(hook, p)
        out.append(m)
    return out


def _candidates(mv: Mover, ring: np.ndarray, towards_post: np.ndarray, choice: float) -> list[np.ndarray]:
    """Top-down grasps of the two bars that run most nearly along the arm, each with the hand
    either way round about the vertical (the ring then stands on the hand's left or right, the
    TCP's x up or down), the seed's preference first."""
    from .. import ring_hook as rh

    normals = [ring[:3, :3] @ n for n in ([1.0, 0, 0], [0, 1.0, 0], [-1.0, 0, 0], [0, -1.0, 0])]
    across = sorted(normals, key=lambda n: abs(float(n @ towards_post)))[:2]
    across.sort(key=lambda n: float(n[1]))
    if choice >= 0.5:
        across.reverse()
    out = []
    for normal in across:
        first = top_down_grasp(ring[:3, 3], normal, mv.commanded_tcp()[:3, 0])
        for turn in (1.0, -1.0):
            grasp = first.copy()
            grasp[:3, :2] *= turn  # the same fingers' line, the hand turned half round
            # stood up, the hand points along the arm; its closing axis stays horizontal
            y_f = grasp[:3, 1] - (grasp[:3, 1] @ towards_post) * towards_post
            x_f = np.cross(y_f / np.linalg.norm(y_f), towards_post)
            # the grasp point: off the bar's middle towards the end that will be at the bottom
            side = -float(x_f[2])  # +1: the TCP's x ends up pointing down
            grasp[:3, 3] = ring[:3, 3] + rh.RING_BAR_MID * normal + side * GRIP_BELOW_CENTRE * grasp[:3, 0]
            grasp[2, 3] = GRIP_HEIGHT
            out.append(grasp)
    return out


def _stood_up(grasp: np.ndarray, towards_post: np.ndarray) -> np.ndarray:
    """The hand's rotation once the ring stands: pointing along the arm, closing axis level."""
    y_f = grasp[:3, 1] - (grasp[:3, 1] @ towards_post) * towards_post
    y_f /= np.linalg.norm(y_f)
    return np.stack([np.cross(y_f, towards_post), y_f, towards_post], axis=1)


def ring_on_hook(mv: Mover) -> None:
    env = mv.sim.env
    ring = matrix(mv.sim.body_poses()["ring"])
    hook = matrix(mv.sim.body_poses()["hook"])
    towards_post = -hook[:3, 0]  # the hand points along the arm, from the tip towards the post
    choice = float(env.expert_choice)
    # the grasp whose way along the arm the arm can follow: known before grasping, from where
    # the TCP will sit on the ring
    plan = None
    candidates = _candidates(mv, ring, towards_post, choice)
    for grasp in candidates:
        offset = np.linalg.inv(ring) @ grasp
        rot = _stood_up(grasp, towards_post) @ offset[:3, :3].T
        goals = _ring_goals(hook, choice, rot)
        tcps = [g @ offset for g in goals]
        back = tcps[-1].copy()
        back[:3, 3] -= towards_post * 0.1
        start = chain_start(mv, tcps + [back])
        if start is not None:
            plan = grasp, start
            break
    grasp, start = plan if plan is not None else (candidates[0], None)
    reach_down_and_close(mv, grasp)
    mv.move(translated(mv.commanded_tcp(), [0, 0, 0.12]), speed=0.12)

    # the ring's rotation once stood up: its rotation in the hand now, carried by the hand's turn
    held = matrix(mv.sim.body_poses()["ring"])[:3, :3]
    rot = _stood_up(grasp, towards_post) @ mv.commanded_tcp()[:3, :3].T @ held
    beyond, over, down = _ring_goals(hook, choice, rot)
    if start is not None:
        move_free_to(mv, start, closed=True)
    mv.move_free(tcp_for_object(mv, "ring", beyond))
    servo(mv, "ring", beyond, iterations=2)
    servo(mv, "ring", over, iterations=2)  # in a straight line along the arm, over the tip
    servo(mv, "ring", down, iterations=2)
    mv.gripper(False)
    mv.move(mv.commanded_tcp(), settle=10)  # the ring settles on the arm
    # back out past the tip below the arm, then up
    back = mv.commanded_tcp()
    back[:3, 3] -= towards_post * 0.1
    mv.move(back, speed=0.1)
    mv.move(translated(back, [0, 0, 0.1]), speed=0.15)


TASK = maniskill_task(
    "ring-on-hook",
    "FociRingOnHook-v1",
    "Hang the ring on the hook.",
    [grasp_subtask("ring", "ring"), SubtaskSpec(OOI, "ring", "hook", "hang the ring on the hook", "open")],
    objects={"ring": "ring", "hook": "hook"},
    expert=ring_on_hook,
    # a square frame: its quarter turns about its axis and its flips look the same
    symmetries={"ring": "square-prism-z"},
    env_modules=("foci_maniskill.ring_hook",),
    grounding_difficulty="hard",
)  # a thin ring (1.5 cm bars) on a thin arm (1.2 cm)
