"""Scripted experts for the articulated tasks (`open-drawer`, `turn-tap`).

Both grasp the moving link's handle top-down from privileged link poses and the handle geometry
the env exposes, mark the subtask start right after closing (as `_grasp_and_lift` does), move
the TCP along the joint's path (a line for the drawer's slide, an arc about the tap's axis),
then release and lift the hand clear.
"""

from __future__ import annotations

import numpy as np

from .motion import Mover, top_down_grasp, translated

DRAWER_PULL_TO = 0.85  # of the drawer's travel, the opening the expert aims for (success needs 0.6)
TAP_TURN_BY = np.deg2rad(80.0)  # the expert's turn (success needs 60 deg)
TAP_ARC_STEP = np.deg2rad(10.0)  # arc split into chords: 10 deg at 8.5 cm sags by 0.3 mm


def _m(pose) -> np.ndarray:
    return np.asarray(pose.matrix, float)


def _reach_down_and_close(mv: Mover, grasp: np.ndarray, approach_height: float = 0.07) -> None:
    mv.move_free(translated(grasp, [0, 0, approach_height]))
    mv.move(grasp, speed=0.1, settle=3)
    mv.gripper(True)
    mv.sim.mark_subtask_start()


def _release_and_lift(mv: Mover, lift: float = 0.06) -> None:
    mv.gripper(False)
    mv.move(translated(mv.commanded_tcp(), [0, 0, lift]), speed=0.12)


def open_drawer(mv: Mover) -> None:
    env = mv.sim.env
    drawer = _m(mv.sim.object_poses()["drawer"])
    handle = (drawer @ np.append(env.handle_center_local, 1.0))[:3]
    pull_axis = drawer[:3, :3] @ env.drawer_axis_local  # out of the cabinet, horizontal
    # Fingers close along the pull axis, straddling the bar: the inner finger then pushes the
    # bar outwards (no reliance on friction). Half a centimetre outwards of the bar's centre
    # keeps the inner finger clear of the drawer front while it goes down.
    grasp = top_down_grasp(handle + 0.005 * pull_axis, pull_axis, mv.commanded_tcp()[:3, 0])
    _reach_down_and_close(mv, grasp)
    opening = float(env.drawer_opening[0])
    # The slide is a straight line, so one straight TCP move along it, slowly for the damping.
    mv.move(translated(mv.commanded_tcp(), (DRAWER_PULL_TO * env.drawer_travel - opening) * pull_axis), speed=0.08, settle=5)
    _release_and_lift(mv)


def _turn_about_z(pose: np.ndarray, pivot: np.ndarray, angle: float) -> np.ndarray:
    """`pose` rotated by `angle` about the vertical line through `pivot`."""
    c, s = np.cos(angle), np.sin(angle)
    turn = np.eye(4)
    turn[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    turn[:3, 3] = pivot - turn[:3, :3] @ pivot
    return turn @ pose


def turn_tap(mv: Mover) -> None:
    env = mv.sim.env
    lever = _m(mv.sim.object_poses()["tap_handle"])  # frame on the axis, +x along the lever
    pivot = lever[:3, 3]
    along = lever[:3, 0]
    grip_at = (lever @ np.append(env.lever_grasp_local, 1.0))[:3]
    # Fingers close across the lever. TCP x along the lever, away from the axis: the turn
    # (counter-clockwise) then unwinds the wrist from its start (q7 = pi/4) through mid-range.
    grasp = top_down_grasp(grip_at, np.cross([0.0, 0.0, 1.0], along), along)
    _reach_down_and_close(mv, grasp)
    start = mv.commanded_tcp()
    steps = int(np.ceil(TAP_TURN_BY / TAP_ARC_STEP))
    for k in range(1, steps + 1):
        mv.move(_turn_about_z(start, pivot, TAP_TURN_BY * k / steps), speed=0.08, settle=0)
    mv.move(mv.commanded_tcp(), settle=4)  # let the lever catch up with the hand
    _release_and_lift(mv)
