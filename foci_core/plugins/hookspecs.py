"""Every hook a Foci plugin can implement. The registry calls them through pluggy.

A plugin module implements any of them with `@foci_core.hookimpl` and is named in the entry-point
group `foci` of its distribution; Foci's built-in plugins are registered exactly that way.

Parts: one hook per kind, `foci_register_<kind>(register)`; `register` is called once per part:

    register(name, factory, config=ConfigClass, aliases={...}, summary="...")

- `name`: lower-case, words joined by '-', unique within its kind across all installed plugins.
- `factory`: the class (or a "module:attribute" string, imported only when the part is built, so
  that heavy modules load lazily); it is called as `factory(config)` and must return an
  instance of the kind's interface in `foci_core.parts.interfaces`.
- `config`: a `foci_core.parts.config.PartConfig` subclass; its fields are the part's recipe keys.
  Left out, the factory's `config_class` attribute is used (else a config with no keys).
- `aliases`: `{alias: {param: value}}`: other names for the part, optionally with preset
  parameters (`fixed20` = `fixed` with `frames: 20`). A list of plain alias names also works.
- `summary`: one line for `foci plugins`; defaults to the first line of the factory's docstring
  when the factory is a class or function (a "module:attribute" string is not imported to read it).

Tasks: `foci_register_task(register)` calls `register(task_spec, simulator="maniskill")` with a
`foci_core.types.TaskSpec` that carries, in `runtime`, whatever its simulator needs to run it.

The CLI, `foci doctor` and run folders ask plugins for their contributions through the last three
hooks, so core holds no list of plugin commands or libraries.
"""

from __future__ import annotations

import pluggy

PROJECT = "foci"
hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


@hookspec
def foci_register_simulator(register):
    """Register simulator backends (`foci_core.parts.interfaces.Simulator`)."""


@hookspec
def foci_register_task(register):
    """Register tasks (`foci_core.types.TaskSpec`) and the simulator that runs them."""


@hookspec
def foci_register_grounding(register):
    """Register groundings (`foci_core.parts.interfaces.Grounding`): what finds each task object's
    points, the robot's and the rest of the scene in the camera's picture."""


@hookspec
def foci_register_segmenter(register):
    """Register interaction-segment finders (`foci_core.parts.interfaces.Segmenter`)."""


@hookspec
def foci_register_pose_estimator(register):
    """Register object pose estimators (`foci_core.parts.interfaces.PoseEstimator`)."""


@hookspec
def foci_register_pointcloud_encoder(register):
    """Register point-cloud token encoders (`foci_core.parts.interfaces.PointCloudEncoder`)."""


@hookspec
def foci_register_text_encoder(register):
    """Register instruction encoders (`foci_core.parts.interfaces.TextEncoder`)."""


@hookspec
def foci_register_goal_head(register):
    """Register trajectory prediction heads (`foci_core.parts.interfaces.GoalHead`)."""


@hookspec
def foci_register_planner(register):
    """Register motion planners (`foci_core.parts.interfaces.MotionPlanner`)."""


@hookspec
def foci_register_embodiment(register):
    """Register gripper adapters (`foci_core.parts.interfaces.Embodiment`)."""


@hookspec
def foci_register_policy(register):
    """Register policies (`foci_core.parts.interfaces.Policy`)."""


@hookspec
def foci_register_commands(app):
    """Add commands to the `foci` command line. `app` is its typer app: use `@app.command()`,
    or `app.add_typer(foci_core.cli.FociTyper(...), name=...)` for a group. Import heavy modules
    inside the command functions: this hook runs on every `foci` call."""


@hookspec
def foci_doctor_checks(probe_devices):
    """Return a list of `foci_core.plugins.doctor.Check` for `foci doctor`: whether what this plugin's
    parts need is installed and works. `probe_devices` False (`foci doctor --no-render`) asks to
    skip checks that start a device (a renderer, a GPU), which can take a minute."""


@hookspec
def foci_run_versions():
    """Return `{library: version}` of the libraries this plugin's parts use (None: not
    installed), for the `versions.json` every run folder records. `foci_core.plugins.doctor.versions_of`
    reads installed versions."""
