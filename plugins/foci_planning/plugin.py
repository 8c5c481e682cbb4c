"""Registers this package's parts with Foci (entry point `planning` in the group `foci`).

Only light modules (configs) are imported here; implementations load when a part is built.
"""

from foci_core import hookimpl

from .config import FclRrtConfig, StraightConfig


@hookimpl
def foci_register_planner(register):
    register(
        "fcl-rrt",
        "foci_planning.fcl_rrt:FclRrtPlanner",
        config=FclRrtConfig,
        aliases=["rrt-connect"],
        summary="RRT-Connect with python-fcl collision checks, shortcuts, TOPP-RA timing",
    )
    register(
        "straight",
        "foci_planning.straight:StraightPlanner",
        config=StraightConfig,
        summary="joint-space line to an IK solution, no collision checking (baseline)",
    )


@hookimpl
def foci_doctor_checks(probe_devices):
    from foci_core.plugins.doctor import package_check

    return [
        package_check("pinocchio", "pinocchio", "pin"),
        package_check("fcl", "fcl", "python-fcl"),
        package_check("toppra", "toppra", "toppra"),
    ]


@hookimpl
def foci_run_versions():
    from foci_core.plugins.doctor import versions_of

    return versions_of(["pin", "python-fcl", "toppra"])
