"""ManiSkill's Fetch under the planner's model, and a Panda-trained skill executed by the Fetch."""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = [pytest.mark.sim, pytest.mark.filterwarnings("ignore::DeprecationWarning")]  # ManiSkill on numpy 2


def _task(name: str):
    from foci_core.plugins.registry import get_registry

    return get_registry().task(name).spec


def test_planner_fk_matches_maniskills_fetch_tcp_over_random_joint_states(fetch_simulator):
    import torch

    from foci_planning.fcl_rrt import FclRrtPlanner

    sim = fetch_simulator
    sim.reset(_task("stack-cube"), 0)
    description = sim.robot_description()
    assert description.name == "fetch" and dict(description.joint_positions)["torso_lift_joint"] > 0.38
    planner = FclRrtPlanner()
    planner.setup(description, sim.dt, base_pose=sim.robot_base_pose())
    assert planner.forward_kinematics(sim.qpos()).allclose(sim.tcp_pose(), atol=1e-4)
    robot = sim.env.agent.robot
    full = robot.get_qpos()[0].clone()
    names = [j.name for j in robot.active_joints]
    arm = [names.index(n) for n in description.arm_joints]
    rng = np.random.default_rng(0)
    lower, upper = np.maximum(planner.kin.lower, -np.pi), np.minimum(planner.kin.upper, np.pi)
    worst = 0.0
    for _ in range(20):
        q = rng.uniform(lower, upper)
        full[arm] = torch.as_tensor(q, dtype=full.dtype)
        robot.set_qpos(full[None])
        dp, da = planner.forward_kinematics(sim.qpos()).distance(sim.tcp_pose())
        assert da < 1e-3
        worst = max(worst, float(dp))
    assert worst < 1e-3, f"planner FK is {1000 * worst:.2f} mm off ManiSkill's TCP"
    sim.reset(_task("stack-cube"), 0)  # leave the arm where an episode starts


def test_fetch_holds_its_base_and_torso_while_the_arm_moves(fetch_simulator):
    from foci_core.types import JointTrajectory

    sim = fetch_simulator
    sim.reset(_task("stack-cube"), 1)
    before = sim.robot_description().held()
    q = sim.qpos() + np.array([0.4, 0.3, -0.3, -0.4, 0.3, -0.3, 0.5])
    sim.execute(JointTrajectory(np.repeat(q[None], 25, 0), np.zeros(25, bool), sim.dt))
    after = sim.robot_description().held()
    for joint in ("root_x_axis_joint", "root_y_axis_joint", "root_z_rotation_joint", "torso_lift_joint"):
        assert abs(after[joint] - before[joint]) < 2e-4, joint
    assert np.max(np.abs(sim.qpos() - q)) < 0.02  # the arm got where it was sent


def test_fetch_refuses_what_it_cannot_do(fetch_simulator):
    from foci_core.errors import PluginError
    from foci_core.plugins.registry import get_registry
    from foci_policies.config import ExecutionSettings
    from foci_policies.execution import Executor

    sim = fetch_simulator
    with pytest.raises(PluginError, match="simulator.robot=fetch"):  # PegInsertionSide: Panda only
        sim.reset(_task("peg-insertion"), 0)
    with pytest.raises(PluginError, match="experts drive the Panda"):
        sim.expert_demo(_task("stack-cube"), 0)
    sim.reset(_task("stack-cube"), 0)
    registry = get_registry()
    executor = Executor(
        sim, registry.build("planner", "fcl-rrt", {}), registry.build("embodiment", "panda", {}), ExecutionSettings()
    )
    with pytest.raises(PluginError, match="embodiment.type=fetch"):
        executor.prepare()


def test_panda_trained_checkpoint_stacks_the_cube_with_the_fetch(fetch_simulator, panda_stack_cube_run):
    """The same checkpoint, no retraining: only the simulator's robot and the embodiment change."""
    from foci_core.recipes.recipe import build_recipe
    from foci_core.running.built_parts import Parts

    recipe, run = panda_stack_cube_run
    fetch_recipe = build_recipe(
        dict(recipe, simulator={"type": "maniskill", "robot": "fetch"}, embodiment={"type": "fetch"}), "<test>"
    )
    parts = Parts(fetch_recipe)
    parts._built["simulator"] = fetch_simulator  # the session's warm Fetch
    policy = parts.policy
    policy.load(run / "checkpoints" / "stack-cube")
    result = policy.run_episode(fetch_simulator, _task("stack-cube"), 10001)
    assert result.success, result.to_dict()
    assert fetch_simulator.robot_description().name == "fetch"
    # before the grasp the policy looked ahead at the place, each of the Fetch's ways to take it
    marks = result.info["grasps_followed"]["0"]
    assert all(len(ways) == 5 for ways in marks) and any(m == 1.0 for ways in marks for m in ways)
