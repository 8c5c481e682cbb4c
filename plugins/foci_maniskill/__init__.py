"""ManiSkill3 / SAPIEN simulator backend with the Franka Panda, and the `relational` task suite.

The public API for a plugin that adds a task of its own (docs/plugins.md, "A task"):

- `maniskill_task` builds the task (light: no SAPIEN import);
- a scripted expert is a function of a `Mover` (straight-line and collision-free TCP moves on the
  freshly reset simulator), raising `ExpertFailure` where it cannot move, and may use the moves
  Foci's own experts share: `top_down_grasp`, `translated`, `matrix`, `grasp_and_lift`,
  `reach_down_and_close`, `release_and_lift`, `place`, `tcp_for_object`, `cube_grasp`,
  `yaw_aligned`, `servo`, `shift_with_object`, `world_yaw`, `tilted`, `lean_for_reach`.

The expert helpers are imported when first used, so `import foci_maniskill` stays light.
"""

from __future__ import annotations

import importlib
from typing import Any

from .taskdef import ManiSkillTask, maniskill_task

EXPERT_HELPERS = (
    "ExpertFailure",
    "Mover",
    "top_down_grasp",
    "translated",
    "matrix",
    "grasp_and_lift",
    "reach_down_and_close",
    "release_and_lift",
    "place",
    "tcp_for_object",
    "cube_grasp",
    "yaw_aligned",
    "servo",
    "shift_with_object",
    "world_yaw",
    "tilted",
    "lean_for_reach",
)

__all__ = ["ManiSkillTask", "maniskill_task", *EXPERT_HELPERS]


def __getattr__(name: str) -> Any:
    if name in EXPERT_HELPERS:
        return getattr(importlib.import_module(".experts", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
