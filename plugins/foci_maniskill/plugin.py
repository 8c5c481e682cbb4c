"""Registers this package's parts with Foci (entry point `maniskill` in the group `foci`).

Only light modules (configs, task definitions) are imported here; the simulator loads SAPIEN when
built.
"""

from foci_core import hookimpl

from .config import ManiSkillConfig
from .tasks import TASKS


@hookimpl
def foci_register_simulator(register):
    register(
        "maniskill",
        "foci_maniskill.simulator:ManiSkillSimulator",
        config=ManiSkillConfig,
        summary="ManiSkill3/SAPIEN, CPU physics, Panda (pd_joint_pos), one front RGB-D camera",
    )


@hookimpl
def foci_register_task(register):
    for spec in TASKS:
        register(spec, simulator="maniskill")


@hookimpl
def foci_doctor_checks(probe_devices):
    from .doctor import checks

    return checks(probe_devices)


@hookimpl
def foci_run_versions():
    from foci_core.plugins.doctor import versions_of

    return versions_of(["sapien", "mani-skill", "gymnasium"])
