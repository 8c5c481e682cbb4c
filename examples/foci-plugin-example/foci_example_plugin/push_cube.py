"""The `push-cube` task: ManiSkill's PushCube-v1 (which Foci does not ship), with a scripted
expert that pushes the cube with the open gripper's front finger.

PushCube puts its goal region (a red-white disc of radius 0.1 m drawn on the table) 0.1 m + its
radius in front of (+x of) the cube, and succeeds once the cube's centre is inside it.

- The disc decides where the cube must end, so it is a task object: a marker (seen by the camera,
  no body, placed at the centre of its points) and the push's goal frame. The subtask says so
  with `moves="cube", goal="goal_region"`: the policy learns the hand's approach to the cube up
  to their contact, then carries the cube along the demonstrated direction in the disc's frame
  as far as the demo did. Without them it would learn only where the hand stops relative to
  the cube where it stood, and push nothing.
- The expert stops the cube 5 cm short of the disc's centre, well inside it: the disc's far side
  lies near the Panda's reach at table height, and pushed to the centre the hand ran out of IK
  solutions on some seeds (docs/plugins.md gives the expert's success over seeds).
"""

from __future__ import annotations

import numpy as np

from foci_core.types import GRIPPER, InteractionKind, SubtaskSpec
from foci_maniskill import Mover, maniskill_task, matrix, top_down_grasp, translated

FINGER_REACH = 0.045  # the open Panda hand: each fingertip's pad this far from the TCP
PUSH_HEIGHT = 0.015  # TCP above the table while pushing (fingertips just clear of it)
SHORT_OF_CENTRE = 0.05  # where the cube stops: this far before the goal's centre (radius 0.1)


def push_cube(mv: Mover) -> None:
    """Behind the cube, fingers open along the push, then straight through to the goal."""
    env = mv.sim.env
    cube = matrix(mv.sim.object_poses()["cube"])
    half = float(env.cube_half_size)
    goal_x = float(env.goal_region.pose.p[0, 0]) - SHORT_OF_CENTRE  # privileged, as experts may be
    # closing axis along +x: the front fingertip meets the cube's back face
    start = top_down_grasp(cube[:3, 3], np.array([1.0, 0.0, 0.0]), mv.commanded_tcp()[:3, 0])
    start[:3, 3] = [cube[0, 3] - half - FINGER_REACH - 0.02, cube[1, 3], PUSH_HEIGHT]
    mv.move_free(translated(start, [0, 0, 0.08]))
    mv.move(start, speed=0.1, settle=3)
    # the front fingertip ends where the cube's back face is when the cube's centre is at goal_x
    travel = (goal_x - half - FINGER_REACH) - start[0, 3]
    mv.move(translated(start, [travel, 0, 0]), speed=0.08, settle=5)


PUSH_CUBE = maniskill_task(
    "push-cube",
    "PushCube-v1",
    "Push the cube forward into the goal region.",
    [
        SubtaskSpec(
            InteractionKind.GOI,
            GRIPPER,
            "cube",
            "push the cube forward to the goal",
            "none",
            moves="cube",
            goal="goal_region",
        )
    ],
    objects={"cube": "obj", "goal_region": "goal_region"},
    markers=("goal_region",),
    expert=push_cube,
    suite="example",
    symmetries={"cube": "cube"},
)
