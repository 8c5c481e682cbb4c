"""Fetch as a robot description: kinematics, collision model and gripper offset, without SAPIEN."""

from __future__ import annotations

import numpy as np
import pytest

from foci_core.geometry.se3 import Pose
from foci_core.plugins.registry import get_registry
from foci_core.robot.descriptions import fetch_description
from foci_core.robot.kinematics import PandaKinematics, RobotKinematics
from foci_embodiments.grippers import FetchGripper
from foci_maniskill.robots import ROBOTS
from foci_planning.collision import CollisionChecker
from foci_planning.config import FclRrtConfig, StraightConfig
from foci_planning.fcl_rrt import FclRrtPlanner
from foci_planning.geometry import urdf_link_shapes
from foci_planning.scenes import HOME_Q, ROBOT_BASE, obstacle_scene
from foci_planning.straight import StraightPlanner
from foci_planning.verify import IndependentChecker

FETCH_BASE = Pose.from_rt(None, ROBOTS["fetch"].base_position)


@pytest.fixture(scope="module")
def fetch():
    return RobotKinematics(fetch_description(), FETCH_BASE)


def _fingertip_depth(kin, q, frame: Pose, links) -> float:
    """How far the finger hulls reach past `frame` along its z (the canonical approach axis)."""
    poses = kin.link_poses(q)
    shapes = urdf_link_shapes(kin.urdf_path)
    inv = frame.inv().matrix
    depth = -np.inf
    for link in links:
        for s in shapes[link]:
            w = poses[link] @ s.local
            v = s.vertices @ w[:3, :3].T + w[:3, 3]
            depth = max(depth, float(((inv[:3, :3] @ v.T).T + inv[:3, 3])[:, 2].max()))
    return depth


def test_fetch_model_moves_only_its_arm(fetch):
    assert fetch.arm_dof == 7 and fetch.joint_names[0] == "shoulder_pan_joint"
    static = fetch.static_frames()
    assert {"base_link", "torso_lift_link", "head_tilt_link", "l_wheel_link"} <= static
    assert not {"shoulder_pan_link", "gripper_link", "l_gripper_finger_link"} & static
    # the continuous roll joints become two-turn revolute joints: one angle each
    assert np.allclose(fetch.upper[[2, 4, 6]], 2 * np.pi)
    # a different torso height moves the TCP by exactly that much
    lower = RobotKinematics(fetch_description().with_joint_positions({"torso_lift_joint": 0.186}), FETCH_BASE)
    q = np.array(ROBOTS["fetch"].ready)
    assert np.allclose(fetch.fk(q).translation - lower.fk(q).translation, [0, 0, 0.2], atol=1e-9)
    for k in range(5):  # IK round trip over random configurations
        qk = fetch.random_configuration(np.random.default_rng(k))
        sol = fetch.ik(fetch.fk(qk), qk + 0.05)
        assert sol is not None and fetch.fk(sol).allclose(fetch.fk(qk), atol=1e-3)


def test_fetch_gripper_maps_the_canonical_tcp_to_its_own_tool_frame(fetch):
    gripper = get_registry().build("embodiment", "fetch", {})
    assert isinstance(gripper, FetchGripper) and gripper.robot == "fetch"
    off = gripper.tcp_offset.rotation
    assert np.allclose(off @ [0, 0, 1], [1, 0, 0])  # canonical approach = gripper_link's x
    assert np.allclose(off @ [0, 1, 0], [0, 1, 0])  # closing across the fingers (y)
    t = Pose.from_rt(np.diag([1.0, -1.0, -1.0]), [0.1, 0.2, 0.3])
    assert gripper.from_robot(gripper.to_robot(t)).allclose(t)
    # both grippers hold an object equally deep: fingertips as far past the canonical TCP
    panda = PandaKinematics(base_pose=ROBOT_BASE)
    panda_depth = _fingertip_depth(panda, HOME_Q, panda.fk(HOME_Q), ["panda_leftfinger", "panda_rightfinger"])
    q = np.array(ROBOTS["fetch"].ready)
    fetch_depth = _fingertip_depth(
        fetch, q, gripper.from_robot(fetch.fk(q)), ["l_gripper_finger_link", "r_gripper_finger_link"]
    )
    assert abs(panda_depth - fetch_depth) < 1e-3
    # the same canonical cloud stands for either gripper in a gripper-object interaction
    assert np.array_equal(gripper.gripper_cloud(64), get_registry().build("embodiment", "panda", {}).gripper_cloud(64))


def test_a_tipped_grasp_reaches_where_the_learned_one_does_not(fetch):
    down = np.diag([1.0, -1.0, -1.0])  # top-down, closing across the table (world -y)
    far = Pose(np.stack([Pose.from_rt(down, [0.2, 0.0, z]).matrix for z in (0.08, 0.02)]))
    learned_only = get_registry().build("embodiment", "fetch", {"grasp_tilt_deg": 0})
    assert learned_only.grasps(far, FETCH_BASE) == [far]  # no tilt: as learned
    gripper = get_registry().build("embodiment", "fetch", {"grasp_tilt_deg": 20})
    tipped, half, learned, back_half, back = gripper.grasps(far, FETCH_BASE)
    assert learned is far
    assert np.allclose(tipped.translation, far.translation)  # same grasp point, same faces held
    assert np.allclose(tipped.rotation[:, :, 1], far.rotation[:, :, 1])  # closing axis kept
    approach = tipped.rotation[-1][:, 2]
    assert np.isclose(np.degrees(np.arctan2(approach[0], -approach[2])), 20.0)  # tips away from the base
    q = np.array(ROBOTS["fetch"].ready)
    assert fetch.ik(gripper.to_robot(far[1]), q, restarts=30, rng=0) is None  # beyond the top-down reach
    assert fetch.ik(gripper.to_robot(tipped[1]), q, restarts=30, rng=0) is not None
    for way, degrees in ((half, 10.0), (back_half, -10.0), (back, -20.0)):
        approach = way.rotation[-1][:, 2]
        assert np.isclose(np.degrees(np.arctan2(approach[0], -approach[2])), degrees)
    # a closing axis that points at the base leaves nothing to tip about
    along = Pose.from_rt(down @ np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]), [0.2, 0.0, 0.02])
    assert gripper.grasps(along, FETCH_BASE)[0].allclose(along)


def test_fetch_ready_pose_puts_the_canonical_tcp_where_the_panda_starts(fetch):
    gripper = FetchGripper()
    panda_start = PandaKinematics(base_pose=ROBOT_BASE).fk(HOME_Q)
    dp, da = gripper.from_robot(fetch.fk(np.array(ROBOTS["fetch"].ready))).distance(panda_start)
    assert dp < 1e-3 and da < 1e-3


def test_fetch_plan_around_the_wall_passes_the_independent_check(fetch):
    study = obstacle_scene()
    gripper = FetchGripper()
    rrt = FclRrtPlanner(FclRrtConfig(seed=0))
    rrt.setup(fetch_description(), 0.05, FETCH_BASE)
    rrt.set_embodiment(gripper)
    start_goal = gripper.to_robot(study.start_tcp)
    start = rrt.inverse_kinematics(start_goal, np.array(ROBOTS["fetch"].ready))
    assert start is not None
    checker = CollisionChecker(rrt.collision_model, study.scene)
    assert checker.contacts(start) == []
    res = rrt.plan_to_pose(start, gripper.to_robot(study.goal_tcp), study.scene)
    assert res.success, res.message
    path = res.trajectory.positions
    assert gripper.from_robot(fetch.fk(path[-1])).allclose(study.goal_tcp, atol=2e-3)
    exact = IndependentChecker(fetch, fetch.description.srdf, study.scene)
    assert exact.contacts(start) == []  # the independent model agrees the robot itself is free
    assert exact.path_contacts(path, 0.005) == []
    # the wall is in the way: the joint-space line to the nearest IK solution hits it
    straight = StraightPlanner(StraightConfig(seed=0))
    straight.setup(fetch_description(), 0.05, FETCH_BASE)
    line = straight.plan_to_pose(start, gripper.to_robot(study.goal_tcp), study.scene)
    assert line.success
    assert any("wall" in pair for _, pairs in exact.path_contacts(line.trajectory.positions, 0.005) for pair in pairs)
