"""`stack-cube`: ManiSkill's StackCube-v1, the red cube onto the green one."""

from __future__ import annotations

from foci_core.types import InteractionKind, SubtaskSpec

from ..experts import Mover, cube_edge, cube_grasp, grasp_and_lift, matrix, place
from ..taskdef import grasp_subtask, maniskill_task

OOI = InteractionKind.OOI


def stack_cube(mv: Mover) -> None:
    grasp_and_lift(mv, cube_grasp(mv, "cube_a"))
    b = matrix(mv.sim.body_poses()["cube_b"])
    place(mv, "cube_a", b[:3, 3] + [0, 0, cube_edge(mv.sim.env)], align_to=b)


TASK = maniskill_task(
    "stack-cube",
    "StackCube-v1",
    "Stack the red cube on the green cube.",
    [
        grasp_subtask("cube_a", "red cube"),
        SubtaskSpec(OOI, "cube_a", "cube_b", "stack the red cube on the green cube", "open"),
    ],
    objects={"cube_a": "cubeA", "cube_b": "cubeB"},
    expert=stack_cube,
    symmetries={"cube_a": "cube", "cube_b": "cube"},
    scaled_env_id="FociScaledStackCube-v1",
    env_modules=("foci_maniskill.scaled",),
)
