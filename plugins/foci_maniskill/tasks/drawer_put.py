"""`drawer-put`: Foci's own FociDrawerPut-v1 (plugins/foci_maniskill/drawer_put.py): open the
drawer, put the cube inside, close the drawer."""

from __future__ import annotations

import numpy as np

from foci_core.types import InteractionKind, SubtaskSpec

from ..experts import (
    Mover,
    cube_grasp,
    grasp_and_lift,
    matrix,
    place,
    reach_down_and_close,
    release_and_lift,
    top_down_grasp,
    translated,
)
from ..taskdef import grasp_subtask, maniskill_task
from .open_drawer import DRAWER_PULL_TO

OOI = InteractionKind.OOI
DRAWER_PUSH_TO = 0.02  # of the drawer's travel, where the expert leaves it shut (success: <= 0.15)


def _handle_grasp(mv: Mover) -> tuple[np.ndarray, np.ndarray]:
    """The top-down grasp of the drawer's bar as it is now, and the pull axis (world)."""
    env = mv.sim.env
    drawer = matrix(mv.sim.body_poses()["drawer"])
    handle = (drawer @ np.append(env.handle_center_local, 1.0))[:3]
    pull_axis = drawer[:3, :3] @ env.drawer_axis_local
    # as open-drawer's expert: fingers along the pull axis, straddling the bar
    return top_down_grasp(handle + 0.005 * pull_axis, pull_axis, mv.commanded_tcp()[:3, 0]), pull_axis


def _slide_drawer_to(mv: Mover, fraction: float) -> None:
    """Hold the handle and move the drawer along its slide to `fraction` of its travel."""
    env = mv.sim.env
    grasp, pull_axis = _handle_grasp(mv)
    reach_down_and_close(mv, grasp)
    opening = float(env.drawer_opening[0])
    mv.move(translated(mv.commanded_tcp(), (fraction * env.drawer_travel - opening) * pull_axis), speed=0.08, settle=5)
    release_and_lift(mv, lift=0.08)


def drawer_put(mv: Mover) -> None:
    env = mv.sim.env
    _slide_drawer_to(mv, DRAWER_PULL_TO)
    mv.sim.mark_subtask_start()  # the scene as the next grasp starts: the drawer open
    grasp_and_lift(mv, cube_grasp(mv, "cube"), lift=0.14)
    # The cube goes onto the floor the open drawer shows outside the cabinet, its faces along
    # the drawer's: between the cabinet's front edge and the drawer's front, nearer either per seed.
    drawer = matrix(mv.sim.body_poses()["drawer"])
    low, high = env.drawer_floor_local()
    opening = float(env.drawer_opening[0])
    edge = env.cabinet_half_depth - opening  # the cabinet's front edge, in the drawer's frame
    half = float(env.cube_half_size[0])
    along = edge + half + env.expert_place_along * (high[0] - edge - 2 * half)
    spot = (drawer @ np.array([along, env.expert_place_across, low[2] + half, 1.0]))[:3]
    place(mv, "cube", spot, align_to=drawer, drop=0.006, hover=0.1)
    mv.sim.mark_subtask_start()
    _slide_drawer_to(mv, DRAWER_PUSH_TO)


DRAWER_GRASP = grasp_subtask("drawer", "drawer handle", "grasp")

TASK = maniskill_task(
    "drawer-put",
    "FociDrawerPut-v1",
    "Open the drawer, put the cube inside and close the drawer.",
    [
        DRAWER_GRASP,
        SubtaskSpec(OOI, "drawer", "cabinet", "pull the drawer open", "open"),
        grasp_subtask("cube", "cube"),
        SubtaskSpec(OOI, "cube", "drawer", "put the cube into the drawer", "open"),
        DRAWER_GRASP,
        SubtaskSpec(OOI, "drawer", "cabinet", "push the drawer closed", "open"),
    ],
    objects={"drawer": "drawer", "cabinet": "cabinet", "cube": "cube"},
    expert=drawer_put,
    jointed=("drawer",),
    symmetries={"cube": "cube"},
    # as open-drawer: the handle and the cabinet's top front edge are what the drawer's moves
    # relate to; the cube's place relates to the drawer's front end, as the handle does
    frames={"drawer": "end+x", "cabinet": "top-end+x"},
    scaled_env_id="FociDrawerPut-v1",
    env_modules=("foci_maniskill.drawer_put",),
)
