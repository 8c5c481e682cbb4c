"""The planner's Panda model against ManiSkill's simulated Panda (needs SAPIEN and Vulkan)."""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = [pytest.mark.sim, pytest.mark.filterwarnings("ignore::DeprecationWarning")]  # ManiSkill on numpy 2


@pytest.fixture(scope="module")
def env():
    backend = pytest.importorskip("foci_maniskill.backend")
    e = backend.open_env("PickCube-v1")
    e.reset(seed=0)
    yield e
    e.close()


def _pose(raw):
    from foci_core.geometry.se3 import Pose

    raw = np.asarray(raw, dtype=np.float64).reshape(-1)
    return Pose.from_pos_quat(raw[:3], raw[3:7], "wxyz")


def test_planned_motion_executes_in_maniskill(env):
    from foci_core.types import PlanningScene
    from foci_planning.fcl_rrt import FclRrtPlanner
    from foci_planning.scenes import box, down_pose, table

    u = env.unwrapped
    agent = u.agent
    base = _pose(agent.robot.pose.raw_pose)
    planner = FclRrtPlanner()
    planner.setup({"urdf": agent.urdf_path}, 1.0 / u.control_freq, base)
    q0 = np.asarray(agent.robot.get_qpos()).reshape(-1)[:7]
    # our kinematics give the simulator's TCP
    dp, da = planner.kin.fk(q0).distance(_pose(agent.tcp.pose.raw_pose))
    assert dp < 1e-4 and da < 1e-3

    cube_before = _pose(u.cube.pose.raw_pose)
    half = float(u.cube_half_size) if np.isscalar(u.cube_half_size) else 0.02
    scene = PlanningScene([table(), box("cube", cube_before.translation, [half] * 3)])
    goal = down_pose(cube_before.translation + [0.0, 0.0, 0.12], yaw=0.5)
    result = planner.plan_to_pose(q0, goal, scene)
    assert result.success, result.message
    for q in result.trajectory.positions:
        env.step(np.append(q, 1.0).astype(np.float32))  # gripper stays open
    # the trajectory's own hold steps (config.hold_steps) let the PD controller settle
    dp, da = _pose(agent.tcp.pose.raw_pose).distance(goal)
    assert dp < 5e-3 and da < 0.05
    moved, _ = _pose(u.cube.pose.raw_pose).distance(cube_before)
    assert moved < 1e-3  # nothing was hit on the way


def test_pick_with_plan_track_and_attached_lift(env):
    """Plan to a pre-grasp, track down (finger contact with the cube allowed), close, then lift
    with the cube attached: the cube still rests on the table at the start of the lift."""
    from foci_core.geometry.se3 import Pose
    from foci_core.types import CollisionObject, PlanningScene
    from foci_planning.fcl_rrt import FclRrtPlanner
    from foci_planning.scenes import box, down_pose, table

    env.reset(seed=3)
    u = env.unwrapped
    agent = u.agent
    planner = FclRrtPlanner()
    planner.setup({"urdf": agent.urdf_path}, 1.0 / u.control_freq, _pose(agent.robot.pose.raw_pose))
    cube = _pose(u.cube.pose.raw_pose)
    half = float(u.cube_half_size)
    yaw = -np.arctan2(cube.rotation[1, 0], cube.rotation[0, 0])  # fingers square to the faces
    centre = cube.translation
    scene = PlanningScene([table(), box("cube", centre, [half] * 3)], allowed_contacts={("gripper", "cube")})

    def run(result, gripper):
        assert result.success, result.message
        for q in result.trajectory.positions:
            env.step(np.append(q, gripper).astype(np.float32))

    q = np.asarray(agent.robot.get_qpos()).reshape(-1)[:7]
    run(planner.plan_to_pose(q, down_pose(centre + [0, 0, 0.1], yaw), scene), 1.0)
    q = np.asarray(agent.robot.get_qpos()).reshape(-1)[:7]
    run(planner.track(q, Pose(down_pose(centre, yaw).matrix[None]), scene), 1.0)
    q = np.asarray(agent.robot.get_qpos()).reshape(-1)[:7]
    for _ in range(15):
        env.step(np.append(q, -1.0).astype(np.float32))  # close on the cube
    assert bool(agent.is_grasping(u.cube)[0])
    tcp = _pose(agent.tcp.pose.raw_pose)
    held = CollisionObject("cube", tcp.inv() @ _pose(u.cube.pose.raw_pose), box_half_extents=np.array([half] * 3))
    carried = PlanningScene([table(), held], attached=held)
    q = np.asarray(agent.robot.get_qpos()).reshape(-1)[:7]
    run(planner.track(q, Pose(down_pose(centre + [0, 0, 0.15], yaw).matrix[None]), carried, gripper_closed=True), -1.0)
    assert bool(agent.is_grasping(u.cube)[0])
    assert _pose(u.cube.pose.raw_pose).translation[2] > centre[2] + 0.1
