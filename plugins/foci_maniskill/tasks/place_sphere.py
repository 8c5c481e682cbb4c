"""`place-sphere`: ManiSkill's PlaceSphere-v1, the blue sphere into the shallow bin."""

from __future__ import annotations

import numpy as np

from foci_core.types import InteractionKind, SubtaskSpec

from ..experts import Mover, grasp_and_lift, matrix, place, top_down_grasp
from ..taskdef import grasp_subtask, maniskill_task

OOI = InteractionKind.OOI


def place_sphere(mv: Mover) -> None:
    sphere = matrix(mv.sim.body_poses()["sphere"])
    x_ref = mv.commanded_tcp()[:3, 0]
    grasp = top_down_grasp(sphere[:3, 3], np.cross([0.0, 0, -1], x_ref), x_ref)
    grasp_and_lift(mv, grasp)
    env = mv.sim.env
    bin_pos = matrix(mv.sim.body_poses()["bin"])[:3, 3]
    # Sphere centre resting on the bin floor: the floor's top plus the radius.
    rest = bin_pos + [0, 0, float(env.radius) + float(env.block_half_size[0])]
    place(mv, "sphere", rest, drop=0.002)


TASK = maniskill_task(
    "place-sphere",
    "PlaceSphere-v1",
    "Place the blue sphere into the shallow bin.",
    [grasp_subtask("sphere", "blue sphere"), SubtaskSpec(OOI, "sphere", "bin", "place the sphere in the bin", "open")],
    objects={"sphere": "obj", "bin": "bin"},
    expert=place_sphere,
    # the bin is a square tray open at the top: the same after a quarter turn about its vertical
    symmetries={"sphere": "sphere", "bin": "quarter-turns-z"},
    scaled_env_id="FociScaledPlaceSphere-v1",
    env_modules=("foci_maniskill.scaled",),
)
