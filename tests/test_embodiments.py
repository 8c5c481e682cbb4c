"""Gripper adapters: the fixed TCP offset transfers a Panda skill to a Robotiq-like gripper."""

from __future__ import annotations

import numpy as np
import pytest

from foci_core.geometry.se3 import Pose
from foci_core.plugins.registry import get_registry
from foci_core.robot.kinematics import PandaKinematics
from foci_core.types import PlanningScene
from foci_embodiments.config import RobotiqGripperConfig
from foci_embodiments.grippers import PandaGripper, RobotiqGripper
from foci_planning.collision import CollisionChecker
from foci_planning.config import FclRrtConfig
from foci_planning.fcl_rrt import FclRrtPlanner
from foci_planning.scenes import HOME_Q, ROBOT_BASE, box, down_pose, table


def planner_with(embodiment) -> FclRrtPlanner:
    planner = FclRrtPlanner(FclRrtConfig(seed=0))
    planner.setup({}, 0.05, ROBOT_BASE)
    planner.set_embodiment(embodiment)
    return planner


def yawed(xyz, yaw) -> Pose:
    c, s = np.cos(yaw), np.sin(yaw)
    return Pose.from_rt(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]), xyz)


def test_offsets_and_registry():
    reg = get_registry()
    panda, robotiq = reg.build("embodiment", "panda", {}), reg.build("embodiment", "robotiq", {})
    assert isinstance(panda, PandaGripper) and isinstance(robotiq, RobotiqGripper)
    assert panda.tcp_offset.allclose(Pose()) and panda.finger_geometry() == []
    off = robotiq.tcp_offset
    assert np.allclose(off.translation, [0, 0, 0.150 - 0.1034]) and np.allclose(off.rotation, np.eye(3))
    turned = RobotiqGripper(RobotiqGripperConfig(mount_yaw_deg=90))
    assert np.allclose(turned.tcp_offset.rotation @ [1, 0, 0], [0, 1, 0])
    t = down_pose([0.1, 0.2, 0.3], yaw=0.4)
    assert turned.from_robot(turned.to_robot(t)).allclose(t)
    names = [s.name for s in robotiq.finger_geometry()]
    assert "robotiq_housing" in names and sum("finger" in n for n in names) == 2


def test_panda_demo_executes_through_robotiq_at_the_same_object_relative_poses():
    """Record a grasp approach with the Panda hand relative to a cube, replay it on a moved cube
    with the Robotiq gripper mounted, and compare the Robotiq's TCP in the cube's frame."""
    kin = PandaKinematics(base_pose=ROBOT_BASE)
    panda, robotiq = PandaGripper(), RobotiqGripper(RobotiqGripperConfig(mount_yaw_deg=90))
    cube_a = yawed([0.0, 0.05, 0.02], 0.4)
    approach = [cube_a @ Pose.from_rt(np.diag([1.0, -1.0, -1.0]), [0, 0, h]) for h in (0.2, 0.12, 0.06, 0.0)]
    scene_a = PlanningScene(
        [table(), box("cube", cube_a.translation, [0.02] * 3)], allowed_contacts={("gripper", "cube")}
    )
    start = kin.ik(down_pose([-0.1, -0.1, 0.3]), HOME_Q)
    demo = planner_with(panda).track(start, Pose.stack(approach), scene_a)
    assert demo.success, demo.message
    demo_tcp = panda.from_robot(kin.fk(demo.trajectory.positions))  # canonical = Panda TCP
    keyframes = np.linspace(0, len(demo_tcp) - 1, 6).astype(int)
    rel = cube_a.inv() @ demo_tcp[keyframes]  # T_rel of the demo's TCP in the cube frame

    cube_b = yawed([-0.1, -0.15, 0.02], -0.5)
    scene_b = PlanningScene(
        [table(), box("cube", cube_b.translation, [0.02] * 3)], allowed_contacts={("gripper", "cube")}
    )
    planner = planner_with(robotiq)
    robot_goals = robotiq.to_robot(cube_b @ rel)
    # the arm's TCP must stop short of the canonical point by the offset (4.66 cm)
    assert np.allclose(np.linalg.norm(robot_goals.translation - (cube_b @ rel).translation, axis=1), 0.0466, atol=1e-9)
    seed = start
    for k in range(len(rel)):
        q = planner.inverse_kinematics(robot_goals[k], seed)
        assert q is not None
        reached = cube_b.inv() @ robotiq.from_robot(kin.fk(q))
        dp, da = reached.distance(rel[k])
        assert dp < 1e-3 and da < 1e-2
        seed = q
    run = planner.track(start, robot_goals, scene_b)
    assert run.success, run.message
    final = cube_b.inv() @ robotiq.from_robot(kin.fk(run.trajectory.positions[-1]))
    dp, da = final.distance(rel[-1])
    assert dp < 1e-3 and da < 1e-2


def test_robotiq_geometry_is_what_gets_collision_checked():
    kin = PandaKinematics(base_pose=ROBOT_BASE)
    scene = PlanningScene([table()])
    # the arm's TCP 3 cm above the table: the Panda's fingertips (0.9 cm past its TCP) clear it,
    # the Robotiq's (4.66 + 1.1 cm past the arm's TCP) do not
    q = kin.ik(down_pose([0.0, 0.0, 0.03]), HOME_Q)
    panda_planner, robotiq_planner = planner_with(None), planner_with(RobotiqGripper())
    assert CollisionChecker(panda_planner.collision_model, scene).contacts(q) == []
    hits = CollisionChecker(robotiq_planner.collision_model, scene).contacts(q)
    assert ("panda_hand", "table") in hits  # the Robotiq shapes stand in for the hand
    model = robotiq_planner.collision_model
    assert "panda_leftfinger" not in {s.name for s in model.shapes}
    assert sum(p == "__tcp__" for p in model.parents) == len(RobotiqGripper().finger_geometry())
    planner = FclRrtPlanner(FclRrtConfig(embodiment="robotiq"))
    planner.setup({}, 0.05, ROBOT_BASE)
    assert CollisionChecker(planner.collision_model, scene).contacts(q)


@pytest.mark.parametrize("bad", [{"tcp_length": 2.0}, {"mount_yaw": 3}])
def test_bad_robotiq_parameters_are_rejected(bad):
    from foci_core.errors import PluginError

    with pytest.raises(PluginError) as err:  # one line naming the part and the parameter
        get_registry().build("embodiment", "robotiq", bad)
    assert "tcp_length" in str(err.value) or "mount_yaw" in str(err.value)
