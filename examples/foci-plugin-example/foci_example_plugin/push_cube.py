"""The `push-cube` task: ManiSkill's PushCube-v1 (which Foci does not ship), with a scripted
expert that pushes the cube with the open gripper's front finger.

PushCube puts its goal region 0.1 m + its radius in front of (+x of) the cube, so one demo's
motion relative to the cube carries over to every scene. The goal region is a visual marker
without collision geometry, so the cube is the task's only object.
"""

from __future__ import annotations

import numpy as np

from foci_core.types import GRIPPER, InteractionKind, SubtaskSpec
from foci_maniskill import maniskill_task
from foci_maniskill.experts import Mover, matrix, top_down_grasp, translated

FINGER_REACH = 0.045  # the open Panda hand: each fingertip's pad this far from the TCP
PUSH_HEIGHT = 0.015  # TCP above the table while pushing (fingertips just clear of it)


def push_cube(mv: Mover) -> None:
    """Behind the cube, fingers open along the push, then straight through to the goal's centre."""
    env = mv.sim.env
    cube = matrix(mv.sim.object_poses()["cube"])
    half = float(env.cube_half_size)
    goal_x = float(env.goal_region.pose.p[0, 0])  # privileged, as experts may be
    # closing axis along +x: the front fingertip meets the cube's back face
    start = top_down_grasp(cube[:3, 3], np.array([1.0, 0.0, 0.0]), mv.commanded_tcp()[:3, 0])
    start[:3, 3] = [cube[0, 3] - half - FINGER_REACH - 0.02, cube[1, 3], PUSH_HEIGHT]
    mv.move_free(translated(start, [0, 0, 0.08]))
    mv.move(start, speed=0.1, settle=3)
    # the front fingertip ends where the cube's back face is when the cube sits on the goal's centre
    travel = (goal_x - half - FINGER_REACH) - start[0, 3]
    mv.move(translated(start, [travel, 0, 0]), speed=0.08, settle=5)


PUSH_CUBE = maniskill_task(
    "push-cube", "PushCube-v1", "Push the cube forward into the goal region.",
    [SubtaskSpec(InteractionKind.GOI, GRIPPER, "cube", "push the cube forward to the goal", "none")],
    objects={"cube": "obj"}, expert=push_cube, suite="example", symmetries={"cube": "cube"})
