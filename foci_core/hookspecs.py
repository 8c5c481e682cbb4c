"""Every hook a Foci plugin can implement: one per kind of part, all of the form
`foci_register_<kind>(register)`.

A plugin module implements any of them with `@foci_core.hookimpl` and is named in the entry-point
group `foci` of its distribution; built-in plugins are registered exactly that way. `register` is
called once per part:

    register(name, factory, config=ConfigClass, aliases={...}, summary="...")

- `name`: lower-case, words joined by '-', unique within its kind across all installed plugins.
- `factory`: the class (or a "module:attribute" string, imported only when the part is built, so
  that heavy modules load lazily); it is called as `factory(config)`.
- `config`: a `foci_core.config.PartConfig` subclass; its fields are the part's recipe keys.
- `aliases`: `{alias: {param: value}}`: other names for the part, optionally with preset
  parameters (`fixed20` = `fixed` with `frames: 20`). A list of plain alias names also works.
- `summary`: one line for `foci plugins`; defaults to the first line of the factory's docstring.

Tasks are data: `foci_register_task(register)` calls `register(task_spec, simulator="maniskill")`
with a `foci_core.types.TaskSpec`.
"""

from __future__ import annotations

import pluggy

PROJECT = "foci"
hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


@hookspec
def foci_register_simulator(register):
    """Register simulator backends (`foci_core.interfaces.Simulator`)."""


@hookspec
def foci_register_task(register):
    """Register tasks (`foci_core.types.TaskSpec`) and the simulator that runs them."""


@hookspec
def foci_register_segmenter(register):
    """Register interaction-segment finders (`foci_core.interfaces.Segmenter`)."""


@hookspec
def foci_register_pose_estimator(register):
    """Register object pose estimators (`foci_core.interfaces.PoseEstimator`)."""


@hookspec
def foci_register_pointcloud_encoder(register):
    """Register point-cloud token encoders (`foci_core.interfaces.PointCloudEncoder`)."""


@hookspec
def foci_register_text_encoder(register):
    """Register instruction encoders (`foci_core.interfaces.TextEncoder`)."""


@hookspec
def foci_register_goal_head(register):
    """Register trajectory prediction heads (`foci_core.interfaces.GoalHead`)."""


@hookspec
def foci_register_planner(register):
    """Register motion planners (`foci_core.interfaces.MotionPlanner`)."""


@hookspec
def foci_register_embodiment(register):
    """Register gripper adapters (`foci_core.interfaces.Embodiment`)."""


@hookspec
def foci_register_policy(register):
    """Register policies (`foci_core.interfaces.Policy`)."""
