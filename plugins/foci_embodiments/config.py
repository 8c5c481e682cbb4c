"""Parameters of the gripper adapters (recipe keys under `embodiment:`). Light imports only."""

from __future__ import annotations

from pydantic import Field

from foci_core.parts.config import EmbodimentConfig


class PandaGripperConfig(EmbodimentConfig):
    """`panda`: the Franka hand the skills are learned with (identity offset)."""


class RobotiqGripperConfig(EmbodimentConfig):
    """`robotiq`: a Robotiq 2F-85-like parallel gripper on the Panda's flange."""

    tcp_length: float = Field(
        0.150, gt=0.05, lt=0.4, description="flange (panda_hand frame) to the gripper's TCP along z, m"
    )
    mount_yaw_deg: float = Field(
        0.0, ge=-180, le=180, description="rotation of the gripper about the flange axis, degrees"
    )
    opening: float = Field(0.085, gt=0, le=0.085, description="finger gap the geometry is modelled at, m")


class FetchGripperConfig(EmbodimentConfig):
    """`fetch`: the Fetch robot's own gripper (run with `simulator.robot: fetch`)."""

    grasp_tilt_deg: float = Field(
        20.0,
        ge=-60,
        le=60,
        description="take each grasp turned about the gripper's closing axis by up to this much, "
        "degrees, its fingertips tipped away from the robot's base (towards it where "
        "negative): the arm reaches further over the table; half that tip, the grasp "
        "as learned and the same tips towards the base are the alternatives, and the "
        "policy takes first those from which it can follow the held object's next "
        "moves. 0: every grasp as learned",
    )
