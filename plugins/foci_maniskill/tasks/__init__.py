"""The `relational` task suite: one module per task, each with its `TaskSpec` (built with
`maniskill_task`: the env, where each object is in it, the robot) and its scripted expert.

The plugin registers `TASKS` through `foci_register_task`, exactly as a third-party plugin
registers a task of its own. No module here imports SAPIEN, so `foci tasks` stays fast.
"""

from __future__ import annotations

from foci_core.types import TaskSpec

from . import (
    crank_turn,
    drawer_put,
    open_drawer,
    peg_insertion,
    place_sphere,
    plug_charger,
    poke_cube,
    pull_cube_tool,
    stack_cube,
    stack_pyramid,
    turn_tap,
)

SUITE = "relational"

TASKS: list[TaskSpec] = [
    m.TASK
    for m in (
        stack_cube,
        place_sphere,
        stack_pyramid,
        peg_insertion,
        plug_charger,
        pull_cube_tool,
        poke_cube,
        open_drawer,
        turn_tap,
    )
]
# the path suite (recipes/suite-path.yaml): tasks whose success depends on the path
TASKS += [m.TASK for m in (crank_turn, drawer_put)]
from . import lift_peg_upright, push_t, shape_sort  # noqa: E402  (the path suite's small shape, reorientation, push)

TASKS += [shape_sort.TASK, lift_peg_upright.TASK, push_t.TASK]
from . import either_slot, ring_on_hook  # noqa: E402  (the path suite's hook and two slots)

TASKS += [ring_on_hook.TASK, either_slot.TASK]
from . import wipe_board  # noqa: E402  (the path suite's wipe: a path a final pose cannot carry)

TASKS += [wipe_board.TASK]
