"""`open-drawer`: Foci's own FociOpenDrawer-v1 (plugins/foci_maniskill/articulated.py): pull
the drawer out of the cabinet by its handle."""

from __future__ import annotations

import numpy as np

from foci_core.types import InteractionKind, SubtaskSpec

from ..experts import Mover, matrix, reach_down_and_close, release_and_lift, top_down_grasp, translated
from ..taskdef import grasp_subtask, maniskill_task

OOI = InteractionKind.OOI


DRAWER_PULL_TO = 0.85  # of the drawer's travel, the opening the expert aims for (success needs 0.6)


def open_drawer(mv: Mover) -> None:
    env = mv.sim.env
    drawer = matrix(mv.sim.body_poses()["drawer"])
    handle = (drawer @ np.append(env.handle_center_local, 1.0))[:3]
    pull_axis = drawer[:3, :3] @ env.drawer_axis_local  # out of the cabinet, horizontal
    # Fingers close along the pull axis, straddling the bar: the inner finger then pushes the
    # bar outwards (no reliance on friction). Half a centimetre outwards of the bar's centre
    # keeps the inner finger clear of the drawer front while it goes down.
    grasp = top_down_grasp(handle + 0.005 * pull_axis, pull_axis, mv.commanded_tcp()[:3, 0])
    reach_down_and_close(mv, grasp)
    opening = float(env.drawer_opening[0])
    # The slide is a straight line, so one straight TCP move along it, slowly for the damping.
    mv.move(
        translated(mv.commanded_tcp(), (DRAWER_PULL_TO * env.drawer_travel - opening) * pull_axis), speed=0.08, settle=5
    )
    release_and_lift(mv)


# The objects are links of one articulation; the moving link is held to the end, and "open"
# releases the handle once the joint has moved.
TASK = maniskill_task(
    "open-drawer",
    "FociOpenDrawer-v1",
    "Pull the drawer out of the cabinet by its handle.",
    [
        grasp_subtask("drawer", "drawer handle", "grasp"),
        SubtaskSpec(OOI, "drawer", "cabinet", "pull the drawer open", "open"),
    ],
    objects={"drawer": "drawer", "cabinet": "cabinet"},
    expert=open_drawer,
    jointed=("drawer",),
    # The handle bar is the drawer link's front end (+x, the pull axis): the grasp relates to it,
    # and the pull to the cabinet's top front edge, from which the drawer is placed. The links'
    # own origins are their boxes' centres, which move away from the handle as the cabinet is
    # built larger, while the handle is sized to hands and stays as it is.
    frames={"drawer": "end+x", "cabinet": "top-end+x"},
    # the env takes object_scale itself
    scaled_env_id="FociOpenDrawer-v1",
    env_modules=("foci_maniskill.articulated",),
)
