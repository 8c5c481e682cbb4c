"""The `cube-on-coaster` task and its scripted expert: pick the cube up, set it on the coaster."""

import numpy as np

from foci_core.types import GRIPPER, InteractionKind, SubtaskSpec
from foci_maniskill import Mover, cube_grasp, grasp_and_lift, maniskill_task, matrix, place

from .env import COASTER_HALF, CUBE_HALF


def cube_on_coaster(mv: Mover) -> None:
    """A top-down grasp of the cube, lifted, then put down on the coaster's centre."""
    grasp_and_lift(mv, cube_grasp(mv, "cube"))
    coaster = matrix(mv.sim.object_poses()["coaster"])  # privileged, as experts may be
    place(mv, "cube", coaster[:3, 3] + np.array([0.0, 0.0, COASTER_HALF[2] + CUBE_HALF]))


CUBE_ON_COASTER = maniskill_task(
    "cube-on-coaster",
    "CubeOnCoaster-v1",
    "Put the red cube on the blue coaster.",
    [
        SubtaskSpec(InteractionKind.GOI, GRIPPER, "cube", "pick up the red cube", "close"),
        SubtaskSpec(InteractionKind.OOI, "cube", "coaster", "put the red cube on the blue coaster", "open"),
    ],
    objects={"cube": "cube", "coaster": "coaster"},
    expert=cube_on_coaster,
    suite="coaster",
    symmetries={"cube": "cube", "coaster": "square-prism-z"},
    env_modules=("foci_task_coaster.env",),
)
