"""What the simulated robot reports of itself, as a real one does: joint positions and limits, the TCP,
the gripper (closed, the fingers' width), the wrist force from its joint torques, its base and its model."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from foci_core.geometry.se3 import Pose
from foci_core.types import (
    RobotDescription,
)

from .sapien_bodies import pose_of


class RobotReadings:
    """Methods of `ManiSkillSimulator`, kept apart (see the module's docstring)."""

    def qpos(self) -> np.ndarray:
        return self.env.agent.robot.get_qpos()[0, self._arm].cpu().numpy().astype(float)

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper limits of the arm joints (rad; a continuous joint's are infinite)."""
        limits = self.env.agent.robot.get_qlimits()[0, self._arm].cpu().numpy().astype(float)
        return limits[:, 0], limits[:, 1]

    def tcp_pose(self) -> Pose:
        return pose_of(self.env.agent.tcp.pose.raw_pose)

    def gripper_closed(self) -> bool:
        return self._closed

    def gripper_width(self) -> float:
        """The fingers' opening (m): the sum of the finger joints' positions (the Panda's and
        the Fetch's fingers each slide from 0, closed, outwards)."""
        robot = self.env.agent.robot
        q = robot.get_qpos()[0].cpu().numpy().astype(float)
        fingers = [i for i, j in enumerate(robot.active_joints) if "finger" in j.name and i not in self._arm]
        return float(sum(q[i] for i in fingers))

    def wrist_force(self) -> np.ndarray:
        """The force at the TCP that the arm's joint torques hold against, as a Panda estimates
        its external wrench from its joint torque sensors: the drives' torques (stiffness times
        the position error, less damping times the velocity; gravity is balanced apart) mapped
        through the TCP's Jacobian. It sees what a held object meets whichever way it is pushed,
        where the contact report sums only the normal impulses on the fingers (friction along
        the finger pads, an insertion's own direction, is not in it)."""
        robot = self.env.agent.robot
        joints = [robot.active_joints[i] for i in self._arm]
        q = robot.get_qpos()[0].cpu().numpy().astype(float)
        qd = robot.get_qvel()[0].cpu().numpy().astype(float)[self._arm]
        target = robot.get_drive_targets()[0].cpu().numpy().astype(float)[self._arm]
        k = np.array([float(j.stiffness[0]) for j in joints])
        d = np.array([float(j.damping[0]) for j in joints])
        limit = np.array([float(j.force_limit[0]) for j in joints])
        torque = np.clip(k * (target - q[self._arm]) - d * qd, -limit, limit)
        wrench = np.linalg.lstsq(self._tcp_jacobian(q[self._arm]).T, torque, rcond=None)[0]
        return -wrench[:3]  # the force the surroundings put on the hand

    def _tcp_jacobian(self, q_arm: np.ndarray) -> np.ndarray:
        """(6, arm joints) world-frame TCP Jacobian from the robot's model (the planner's
        kinematics), rebuilt when the robot or its base changed."""
        from foci_core.robot.kinematics import RobotKinematics

        robot, base = self.robot_description(), self.robot_base_pose()
        key = (repr(robot), tuple(np.round(base.matrix, 6).ravel()))
        if getattr(self, "_kinematics", None) is None or self._kinematics[0] != key:
            self._kinematics = (key, RobotKinematics(robot, base_pose=base))
        return self._kinematics[1].jacobian(q_arm)

    def robot_base_pose(self) -> Pose:
        return pose_of(self.env.agent.robot.pose.raw_pose)

    def robot_description(self) -> RobotDescription:
        """The robot's model (foci_core.robot.descriptions), its base, torso and head at their values now."""
        from dataclasses import replace

        from foci_core.robot.descriptions import robot_description

        urdf = Path(self.env.agent.urdf_path)
        srdf = urdf.with_suffix(".srdf")
        d = replace(robot_description(self._robot.name), urdf=urdf, srdf=srdf if srdf.is_file() else None)
        robot = self.env.agent.robot
        qpos = robot.get_qpos()[0].cpu().numpy().astype(float)
        moving = set(d.arm_joints) | set(d.finger_joints)  # the fingers are modelled open
        held = {j.name: round(float(qpos[i]), 6) for i, j in enumerate(robot.active_joints) if j.name not in moving}
        return d.with_joint_positions(held)
