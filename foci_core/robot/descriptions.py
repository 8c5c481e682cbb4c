"""Descriptions of the robots ManiSkill ships (Panda, Fetch), read from the installed package.

The files come straight from `mani_skill/assets/robots/` (the package is not imported, so neither
is SAPIEN). A simulator reports the same description with its live joint values
(`RobotDescription.with_joint_positions`); without one the planner models the Panda.

    panda_description()    # 7 arm joints, TCP `panda_hand_tcp`, fingers held open
    fetch_description()    # 7 arm joints, TCP `gripper_link`; base, torso, head held still
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

from foci_core.errors import EnvironmentProblem, PluginError
from foci_core.types import RobotDescription

# The Franka datasheet's joint acceleration limits (rad/s^2); the URDF gives only velocities.
PANDA_ACCELERATION_LIMITS = (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)
# Fetch's own MoveIt configuration (fetch_moveit_config/config/joint_limits.yaml), rad/s^2.
FETCH_ACCELERATION_LIMITS = (1.5, 1.0, 1.5, 1.5, 1.5, 2.5, 2.5)

FETCH_ARM_JOINTS = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "upperarm_roll_joint",
    "elbow_flex_joint",
    "forearm_roll_joint",
    "wrist_flex_joint",
    "wrist_roll_joint",
)
# ManiSkill's Fetch reset (TableSceneBuilder), fingers open as the first action leaves them
FETCH_HELD = {
    "torso_lift_joint": 0.386,
    "head_pan_joint": 0.0,
    "head_tilt_joint": 0.0,
    "root_x_axis_joint": 0.0,
    "root_y_axis_joint": 0.0,
    "root_z_rotation_joint": 0.0,
    "l_gripper_finger_joint": 0.05,
    "r_gripper_finger_joint": 0.05,
}


def maniskill_robot_dir(name: str) -> Path:
    """The folder of one of ManiSkill's robot descriptions, found without importing mani_skill."""
    spec = importlib.util.find_spec("mani_skill")
    if spec is None or not spec.submodule_search_locations:
        raise EnvironmentProblem(
            f"the {name} URDF comes from the mani_skill package, which is not installed: pip install mani-skill==3.0.1"
        )
    return Path(next(iter(spec.submodule_search_locations))) / "assets" / "robots" / name


def _files(name: str, stem: str) -> tuple[Path, Path]:
    folder = maniskill_robot_dir(name)
    urdf = folder / f"{stem}.urdf"
    if not urdf.is_file():
        raise EnvironmentProblem(f"no {urdf.name} under {folder}; reinstall mani-skill==3.0.1")
    return urdf, folder / f"{stem}.srdf"


def panda_description(finger_opening: float = 0.04) -> RobotDescription:
    urdf, srdf = _files("panda", "panda_v2")
    return RobotDescription(
        name="panda",
        urdf=urdf,
        srdf=srdf,
        arm_joints=tuple(f"panda_joint{i}" for i in range(1, 8)),
        tcp_frame="panda_hand_tcp",
        gripper_links=("panda_hand", "panda_leftfinger", "panda_rightfinger"),
        acceleration_limits=PANDA_ACCELERATION_LIMITS,
        finger_joints=("panda_finger_joint1", "panda_finger_joint2"),
        joint_positions=(("panda_finger_joint1", finger_opening), ("panda_finger_joint2", finger_opening)),
    )


def fetch_description() -> RobotDescription:
    urdf, srdf = _files("fetch", "fetch")
    return RobotDescription(
        name="fetch",
        urdf=urdf,
        srdf=srdf,
        arm_joints=FETCH_ARM_JOINTS,
        tcp_frame="gripper_link",
        gripper_links=("gripper_link", "l_gripper_finger_link", "r_gripper_finger_link"),
        acceleration_limits=FETCH_ACCELERATION_LIMITS,
        finger_joints=("l_gripper_finger_joint", "r_gripper_finger_joint"),
        joint_positions=tuple(sorted(FETCH_HELD.items())),
    )


DESCRIPTIONS = {"panda": panda_description, "fetch": fetch_description}


def robot_description(name: str) -> RobotDescription:
    try:
        return DESCRIPTIONS[name]()
    except KeyError:
        raise PluginError(f"unknown robot '{name}'; known: {', '.join(sorted(DESCRIPTIONS))}") from None
