"""`poke-cube`: ManiSkill's PokeCube-v1, a grasped peg pokes the cube into the goal region."""

from __future__ import annotations

import numpy as np

from foci_core.types import InteractionKind, SubtaskSpec

from ..experts import (
    Mover,
    grasp_and_lift,
    lean_for_reach,
    matrix,
    tcp_for_object,
    top_down_grasp,
    translated,
    world_yaw,
)
from ..taskdef import grasp_subtask, maniskill_task

OOI = InteractionKind.OOI


def poke_cube(mv: Mover) -> None:
    env = mv.sim.env
    peg = matrix(mv.sim.body_poses()["peg"])
    x_ref = mv.commanded_tcp()[:3, 0]
    half_len, half_width = float(env.peg_half_length), float(env.peg_half_width)
    # Grasp 8 cm towards the tail: the cube's goal can be near the arm's reach, and the
    # further back the hand holds the peg, the less far the TCP has to go.
    cube = matrix(mv.sim.body_poses()["cube"])
    goal_xy = cube[:2, 3] + [0.05 + float(env.goal_radius), 0.0]
    # Peg along world x, head 3 cm behind the cube's back face, just above the table.
    start = world_yaw(cube, 0.0)
    start[:3, 3] = [cube[0, 3] - float(env.cube_half_size) - 0.03 - half_len, cube[1, 3], half_width + 0.004]
    travel = goal_xy[0] - cube[0, 3] + 0.03
    top_down = top_down_grasp((peg @ np.array([-0.08, 0.0, 0.0, 1.0]))[:3], peg[:3, 1], x_ref)
    grasp = lean_for_reach(
        mv, top_down, peg, peg[:3, 0], [translated(start, [0, 0, 0.06]), start, translated(start, [travel, 0, 0])]
    )
    grasp_and_lift(mv, grasp, lift=0.06)
    mv.move_free(translated(tcp_for_object(mv, "peg", start), [0, 0, 0.06]))
    mv.move(tcp_for_object(mv, "peg", start), speed=0.1, settle=3)
    # Push along x: the flat head squares the cube up, then carries it to the goal's centre.
    mv.move(translated(mv.commanded_tcp(), [travel, 0, 0]), speed=0.08, settle=8)


TASK = maniskill_task(
    "poke-cube",
    "PokeCube-v1",
    "Grasp the peg and poke the cube into the goal region.",
    [
        grasp_subtask("peg", "peg"),
        # success is decided by a third frame: the red-white target on the table the cube must end on
        SubtaskSpec(
            OOI, "peg", "cube", "push the cube to the goal with the peg", "none", moves="cube", goal="goal_region"
        ),
    ],
    objects={"peg": "peg", "cube": "cube", "goal_region": "goal_region"},
    expert=poke_cube,
    # PokeCube's peg is one colour end to end: a square prism in shape and looks
    symmetries={"peg": "square-prism-x", "cube": "cube"},
    markers=("goal_region",),
    camera=((0.85, 0.0, 0.65), (0.05, 0.0, 0.0)),  # further back: the goal lies near the table's edge
    scaled_env_id="FociScaledPokeCube-v1",
    env_modules=("foci_maniskill.scaled",),
    grounding_difficulty="hard",
)  # a thin peg of one colour end to end
