"""`stack-pyramid`: ManiSkill's StackPyramid-v1, two cubes side by side and a third on top."""

from __future__ import annotations

import numpy as np

from foci_core.types import InteractionKind, SubtaskSpec

from ..experts import Mover, cube_edge, cube_grasp, grasp_and_lift, matrix, place
from ..taskdef import grasp_subtask, maniskill_task

OOI = InteractionKind.OOI


def stack_pyramid(mv: Mover) -> None:
    edge = cube_edge(mv.sim.env)
    grasp_and_lift(mv, cube_grasp(mv, "cube_a"))
    poses = mv.sim.body_poses()
    a, b = matrix(poses["cube_a"]), matrix(poses["cube_b"])
    # B's face towards A, of those across the fingers' closing axis: opening the gripper then
    # cannot knock B away.
    closing = mv.commanded_tcp()[:3, 1]
    faces = [f for f in (b[:3, 0], b[:3, 1], -b[:3, 0], -b[:3, 1]) if abs(f @ closing) < 0.75]
    c_xy = matrix(poses["cube_c"])[:2, 3]

    def score(f: np.ndarray) -> float:
        spot = b[:2, 3] + f[:2] * (edge + 0.002)
        blocked = np.linalg.norm(spot - c_xy) < 0.075  # the spot, or the fingers there, hit C
        return float(f @ (a[:3, 3] - b[:3, 3])) - (10.0 if blocked else 0.0)

    side = max(faces, key=score)
    a_goal = b[:3, 3] + side * (edge + 0.002)
    a_goal[2] = b[2, 3]
    place(mv, "cube_a", a_goal, align_to=b)
    mv.sim.mark_subtask_start()
    grasp_and_lift(mv, cube_grasp(mv, "cube_c"), lift=0.12)
    poses = mv.sim.body_poses()
    a, b = matrix(poses["cube_a"]), matrix(poses["cube_b"])
    top = 0.5 * (a[:3, 3] + b[:3, 3]) + [0, 0, edge]
    place(mv, "cube_c", top, align_to=b, hover=0.05)


TASK = maniskill_task(
    "stack-pyramid",
    "StackPyramid-v1",
    "Put the red cube next to the green cube, then the blue cube on top of both.",
    [
        grasp_subtask("cube_a", "red cube"),
        SubtaskSpec(OOI, "cube_a", "cube_b", "place the red cube next to the green cube", "open"),
        grasp_subtask("cube_c", "blue cube"),
        SubtaskSpec(
            OOI, "cube_c", "cube_b", "stack the blue cube on the red and green cubes", "open", touches=("cube_a",)
        ),
    ],
    objects={"cube_a": "cubeA", "cube_b": "cubeB", "cube_c": "cubeC"},
    expert=stack_pyramid,
    symmetries={"cube_a": "cube", "cube_b": "cube", "cube_c": "cube"},
    scaled_env_id="FociScaledStackPyramid-v1",
    env_modules=("foci_maniskill.scaled",),
)
