"""foci-task-coaster: the `cube-on-coaster` task (a cube picked up and set on a flat coaster)."""

from foci_core import hookimpl


@hookimpl
def foci_register_task(register):
    from .task import CUBE_ON_COASTER

    register(CUBE_ON_COASTER, simulator="maniskill")
