"""The robots the `maniskill` simulator runs (`simulator.robot`): the Panda and ManiSkill's Fetch.

The Panda stands where each ManiSkill task puts it. ManiSkill puts the Fetch 1.05 m behind the
table's centre with its wheels on the floor, 0.92 m below the table top; from there a top-down
grasp reaches only x < -0.23 m, while the tasks' objects lie around x = 0. The Fetch here stands
as it would at a desk: 15 cm higher relative to the table (a 0.77 m desk; the Panda's table
height perturbation moves a base the same way) and 0.36 m further forward, its base and the foot
of its torso in the knee space under the table top (the table's collision box no longer collides
with them; they never move). Its torso, where it passes the table top's height, stays 1 cm
behind the table's edge. It starts with its arm in `READY`, which puts the canonical TCP where the
Panda's starts (0.17 m above the table's centre, pointing down), so that both robots begin an
episode from the same tool pose and the front camera sees the same scene.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FETCH_WHEELS_BIT, FETCH_BASE_BIT = 30, 31  # ManiSkill's collision-group bits (group 2) of the Fetch
TABLE_ACTOR = "table-workspace"
ANCHOR_STIFFNESS, ANCHOR_DAMPING = 1e6, 1e4  # N/m (N m/rad) and N s/m: 1 mm off takes 1 kN


@dataclass(frozen=True)
class SimRobot:
    name: str
    uid: str | None  # ManiSkill robot uid; None: the task's own (panda or panda_wristcam)
    base_position: tuple[float, float, float] | None = None  # None: where the task puts it
    ready: tuple[float, ...] | None = None  # arm joint positions at the start of an episode
    knee_space: tuple[str, ...] = ()  # links the table does not collide with
    # joints held where they start by a stiff position drive: a base whose pd_joint_pos part
    # commands velocities only, and a torso whose part (1 kN/m as shipped) a 10 N push of the
    # hand on the table would lower by a centimetre; the simulator's hold action targets their start
    anchored: tuple[str, ...] = ()


ROBOTS: dict[str, SimRobot] = {
    "panda": SimRobot("panda", None),
    "fetch": SimRobot(
        "fetch",
        "fetch",
        # ManiSkill's (-1.05, 0, -0.9196), 0.36 m forward and 0.15 m up
        base_position=(-0.69, 0.0, -0.7696),
        # the arm in its vertical plane, elbow up, fingers closing across y: the IK solution for
        # the Panda's start TCP (tests/test_fetch.py checks that the canonical TCP lands there)
        ready=(0.0, -0.75956, 0.0, 1.23993, 0.0, 1.09043, 3.14159),
        knee_space=(
            "base_link",
            "r_wheel_link",
            "l_wheel_link",
            "torso_fixed_link",
            "bellows_link2",
            "estop_link",
            "laser_link",
        ),
        anchored=(
            "root_x_axis_joint",
            "root_y_axis_joint",
            "root_z_rotation_joint",
            "torso_lift_joint",
            "head_pan_joint",
            "head_tilt_joint",
        ),
    ),
}


def place(env, robot: SimRobot) -> None:
    """Put the freshly reset robot where `robot` says: its base, its arm, the table's contacts."""
    import sapien

    agent = env.agent
    if robot.base_position is not None:
        raw = agent.robot.pose.raw_pose[0].cpu().numpy().astype(float)
        agent.robot.set_pose(sapien.Pose(p=list(robot.base_position), q=raw[3:]))
    if robot.knee_space:
        table = env.scene.actors.get(TABLE_ACTOR)
        if table is not None:
            table.set_collision_group_bit(group=2, bit_idx=FETCH_BASE_BIT, bit=1)
            table.set_collision_group_bit(group=2, bit_idx=FETCH_WHEELS_BIT, bit=1)
        for name in robot.knee_space:
            link = agent.robot.links_map.get(name)
            if link is not None and name not in ("r_wheel_link", "l_wheel_link"):
                link.set_collision_group_bit(group=2, bit_idx=FETCH_BASE_BIT, bit=1)
    for name in robot.anchored:
        joint = agent.robot.joints_map[name]
        joint.set_drive_properties(ANCHOR_STIFFNESS, ANCHOR_DAMPING)
        joint.set_drive_target(joint.qpos.clone())
    if robot.ready is not None:
        names = [j.name for j in agent.robot.active_joints]
        qpos = agent.robot.get_qpos()[0].cpu().numpy().astype(np.float32)
        arm = [names.index(n) for n in agent.arm_joint_names]
        qpos[arm] = np.asarray(robot.ready, np.float32)
        agent.reset(qpos)  # also puts the controllers' targets there
