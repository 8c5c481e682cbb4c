"""The `disturbance` perturbation: at the stated moment the named object is moved on the table by
the drawn amount (or, held, turned in the grasp), the same way for the same seed."""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def simulator():
    from foci_maniskill.simulator import ManiSkillSimulator

    sim = ManiSkillSimulator()
    yield sim
    sim.close()


def _disturbed(sim, **disturbance):
    """`sim` with the recipe's disturbance set to this from its next reset on."""
    from foci_maniskill.config import DisturbanceConfig

    sim.config.perturbations.disturbance = DisturbanceConfig(**disturbance)
    return sim


def _stack_cube():
    from foci_core.plugins.registry import get_registry

    return get_registry().task("stack-cube").spec


def _grasp(sim):
    """The stack-cube expert's grasp of the red cube, up to the closing of the fingers."""
    from foci_maniskill.experts import Mover, cube_grasp, translated

    mv = Mover(sim)
    grasp = cube_grasp(mv, "cube_a")
    mv.move_free(translated(grasp, [0, 0, 0.08]))
    mv.move(grasp, speed=0.12, settle=3)
    before = sim.body_poses()
    mv.gripper(True)
    return before, sim.body_poses()


def _yaw_between(a, b) -> float:
    r = b.rotation @ a.rotation.T
    return float(np.degrees(np.arctan2(r[1, 0], r[0, 0])))


def test_the_target_is_moved_after_the_grasp_by_the_drawn_amount_and_again_for_the_seed(simulator):
    sim = _disturbed(simulator, when="grasp", object="target", shift=[0.03, 0.08], yaw_deg=[10, 30])
    task = _stack_cube()
    sim.reset(task, seed=5)
    before, after = _grasp(sim)
    notes = sim.episode_notes()["disturbance"]
    assert notes["object"] == "cube_b" and notes["done"] == "moved" and notes["subtask"] == 1
    moved = after["cube_b"].translation - before["cube_b"].translation
    assert 0.03 - 1e-3 <= np.linalg.norm(moved[:2]) <= 0.08 + 1e-3
    assert np.linalg.norm(moved[:2]) == pytest.approx(notes["shift_m"], abs=2e-3)
    assert abs(moved[2]) < 2e-3  # on the table still
    turned = _yaw_between(before["cube_b"], after["cube_b"])
    # a cube's yaw is seen modulo its quarter turns
    assert min(abs(turned - notes["yaw_deg"] + k * 90) for k in range(-4, 5)) < 1.0
    assert 10 - 1e-6 <= abs(notes["yaw_deg"]) <= 30 + 1e-6
    # the held cube is not what moved
    assert sim.is_grasping("cube_a")
    sim.reset(task, seed=5)
    _grasp(sim)
    assert sim.episode_notes()["disturbance"] == notes
    sim.reset(task, seed=6)
    assert sim.episode_notes() == {}  # nothing done before its moment
    _grasp(sim)
    assert sim.episode_notes()["disturbance"]["shift_m"] != notes["shift_m"]


def test_a_held_source_slips_about_the_closing_axis_once_lifted_and_stays_turned(simulator):
    """Turned while it still rests on the table, a held object is turned back level by the table
    at the next step (a slip the policy would see once and then never again): the slip waits
    until it is lifted, and then lasts."""
    from foci_maniskill.experts import Mover, translated

    sim = _disturbed(simulator, when="grasp", object="source", shift=[0.05, 0.05], yaw_deg=[15, 15])
    sim.reset(_stack_cube(), seed=5)
    _, grasped = _grasp(sim)
    assert "disturbance" not in sim.episode_notes()  # on the table still
    in_hand = sim.tcp_pose().inv() @ grasped["cube_a"]
    mv = Mover(sim)
    mv.move(translated(sim.tcp_pose().matrix, [0, 0, 0.06]), speed=0.12, settle=10)  # lifted, then held still
    notes = sim.episode_notes()["disturbance"]
    # after the grasp the subtask under way is the place, whose source is the held cube
    assert notes["object"] == "cube_a" and notes["done"] == "slip"
    assert sim.is_grasping("cube_a")  # still held, turned in the fingers
    assert sim.gripper_width() > 0.03  # the fingers stand on the cube (4 cm), not closed on nothing
    now = sim.tcp_pose().inv() @ sim.body_poses()["cube_a"]
    turn = now.rotation @ in_hand.rotation.T  # in the hand's frame, whose y the fingers close along
    angle = np.degrees(np.arccos(np.clip((np.trace(turn) - 1) / 2, -1, 1)))
    assert 8.0 < angle < 18.0  # the drawn 15 degrees, less what settling gives back
    rotvec_axis = np.array([turn[2, 1] - turn[1, 2], turn[0, 2] - turn[2, 0], turn[1, 0] - turn[0, 1]])
    assert abs(rotvec_axis[1]) / np.linalg.norm(rotvec_axis) > 0.9


def test_a_bad_disturbance_object_is_one_line(simulator):
    from foci_core.errors import PluginError

    sim = _disturbed(simulator, when="grasp", object="nosuch", shift=[0.03, 0.08])
    with pytest.raises(PluginError, match="disturbance.object: task 'stack-cube' has no object 'nosuch'"):
        sim.reset(_stack_cube(), seed=1)


def test_a_step_disturbance_falls_at_its_control_step(simulator):
    from foci_core.types import JointTrajectory

    sim = _disturbed(simulator, when="step", step=3, object="cube_b", shift=[0.04, 0.04], yaw_deg=[0, 0])
    sim.reset(_stack_cube(), seed=2)
    start = sim.body_poses()["cube_b"].translation
    hold = np.repeat(sim.commanded_qpos()[None], 2, 0)
    sim.execute(JointTrajectory(hold, np.zeros(2, bool), sim.dt))  # steps 1-2
    assert sim.episode_notes() == {}
    sim.execute(JointTrajectory(hold, np.zeros(2, bool), sim.dt))  # steps 3-4
    notes = sim.episode_notes()["disturbance"]
    assert notes["step"] == 3 and notes["done"] == "moved"
    assert np.linalg.norm(sim.body_poses()["cube_b"].translation[:2] - start[:2]) == pytest.approx(0.04, abs=2e-3)
