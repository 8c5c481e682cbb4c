"""Registers this package's parts with Foci (entry point `embodiments` in the group `foci`).

Only light modules (configs) are imported here; implementations load when a part is built.
"""

from foci_core import hookimpl

from .config import FetchGripperConfig, PandaGripperConfig, RobotiqGripperConfig


@hookimpl
def foci_register_embodiment(register):
    register(
        "panda",
        "foci_embodiments.grippers:PandaGripper",
        config=PandaGripperConfig,
        aliases=["franka"],
        summary="the Franka Panda hand (canonical TCP, identity offset)",
    )
    register(
        "robotiq",
        "foci_embodiments.grippers:RobotiqGripper",
        config=RobotiqGripperConfig,
        aliases=["robotiq-2f85"],
        summary="Robotiq 2F-85-like gripper: fixed TCP offset and its own finger geometry",
    )
    register(
        "fetch",
        "foci_embodiments.grippers:FetchGripper",
        config=FetchGripperConfig,
        summary="Fetch's own gripper: its tool frame from the canonical TCP; its URDF's fingers",
    )
