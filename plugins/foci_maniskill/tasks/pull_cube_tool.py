"""`pull-cube-tool`: ManiSkill's PullCubeTool-v1, the L-shaped tool pulls the cube closer."""

from __future__ import annotations

import numpy as np

from foci_core.types import ROBOT_BASE, InteractionKind, SubtaskSpec

from ..experts import (
    Mover,
    grasp_and_lift,
    lean_for_reach,
    matrix,
    servo,
    shift_with_object,
    tcp_for_object,
    top_down_grasp,
    translated,
)
from ..taskdef import grasp_subtask, maniskill_task

OOI = InteractionKind.OOI


def pull_cube_tool(mv: Mover) -> None:
    env = mv.sim.env
    tool = matrix(mv.sim.body_poses()["tool"])
    cube = matrix(mv.sim.body_poses()["cube"])
    x_ref = mv.commanded_tcp()[:3, 0]
    half_hook, handle = float(env.hook_length) / 2, float(env.handle_length)
    # Tool frame: handle along +x from the origin, hook at the far end on the +y side.
    # Put the hook's inner face 1.5 cm beyond the cube, the cube inside the hook's width.
    # (The hook spans y in [0, 2 width]; the cube's centre goes at 1.2 widths, 6 cm as shipped.)
    hook_inner_x = handle - 2 * half_hook
    cube_half = float(env.cube_half_size)
    goal = np.eye(4)
    goal[:3, 3] = [
        cube[0, 3] + cube_half + 0.015 - hook_inner_x,
        cube[1, 3] - 1.2 * float(env.width),
        float(env.height) / 2 + 0.004,
    ]
    above = translated(goal, [0, 0, 2 * cube_half + 0.005])  # the tool's bottom clears the cube
    pull = cube[0, 3] + 0.12  # towards the robot until the cube is well inside the success radius
    # Grasp the handle 5 cm along it (near enough to the centre of mass to hold it level),
    # leaning back if the hook must go beyond a top-down hand's reach.
    top_down = top_down_grasp((tool @ np.array([0.05, 0.0, 0.0, 1.0]))[:3], tool[:3, 1], x_ref)
    grasp = lean_for_reach(mv, top_down, tool, tool[:3, 0], [above, goal, translated(goal, [-pull, 0, 0])])
    grasp_and_lift(mv, grasp, lift=0.08)
    mv.move_free(tcp_for_object(mv, "tool", above))
    servo(mv, "tool", above, iterations=2)  # the tool turns in the hand under its own weight
    shift_with_object(mv, "tool", above, goal, speed=0.1)
    mv.move(translated(mv.commanded_tcp(), [-pull, 0, 0]), speed=0.12, settle=5)


TASK = maniskill_task(
    "pull-cube-tool",
    "PullCubeTool-v1",
    "Use the L-shaped tool to pull the cube closer.",
    [
        grasp_subtask("tool", "L-shaped tool"),
        # success is decided by a third frame: how close the cube ends to the robot's base
        SubtaskSpec(
            OOI,
            "tool",
            "cube",
            "pull the cube towards the robot with the tool",
            "none",
            moves="cube",
            goal=ROBOT_BASE,
            contact_frame="goal",
        ),
    ],
    objects={"tool": "l_shape_tool", "cube": "cube"},
    expert=pull_cube_tool,
    symmetries={"cube": "cube"},
    scaled_env_id="FociScaledPullCubeTool-v1",
    env_modules=("foci_maniskill.scaled",),
)
