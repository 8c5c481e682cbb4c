"""The path suite's articulated tasks (crank-turn, drawer-put) in the simulator: their success
checks read what the task asks (whole turns, the cube inside a shut drawer), the camera sees
every object, and the scripted experts succeed with consistent demos."""

from __future__ import annotations

import numpy as np
import pytest
import torch

pytestmark = pytest.mark.sim

EXPERT_SEEDS = {"crank-turn": [3, 4], "drawer-put": [5, 6]}


@pytest.fixture(scope="module")
def sim(maniskill):
    return maniskill


def _spec(name):
    from foci_core.plugins.registry import get_registry

    return get_registry().task(name).spec


def test_the_crank_counts_whole_turns_from_its_start(sim):
    from foci_maniskill.crank import CRANK_SUCCESS_TURN

    sim.reset(_spec("crank-turn"), seed=4)
    crank = sim.env.crank
    start, knob = (float(v) for v in crank.get_qpos()[0])
    assert not sim.success()

    def turn_to(angle: float) -> None:
        crank.set_qpos(torch.tensor([[angle, knob]], dtype=torch.float32))
        crank.set_qvel(torch.zeros((1, 2)))

    turn_to(start + CRANK_SUCCESS_TURN - 0.1)
    assert not sim.success()
    turn_to(start + CRANK_SUCCESS_TURN + 0.1)  # where it started, a turn on: done
    assert sim.success()
    turn_to(start - CRANK_SUCCESS_TURN - 0.1)  # a turn the wrong way round does not count
    assert not sim.success()


def test_the_knob_spins_freely_on_the_arm(sim):
    """The crank's second joint: turning the arm under a knob held still leaves the knob's
    orientation in the world as it was (the hand keeps its own)."""
    sim.reset(_spec("crank-turn"), seed=2)
    crank = sim.env.crank
    arm, knob = (float(v) for v in crank.get_qpos()[0])
    joints = crank.get_active_joints()
    assert [j.type[0] for j in joints] == ["revolute_unwrapped", "revolute_unwrapped"]
    before = sim.object_poses()["crank_knob"].matrix[:3, :3].copy()
    crank.set_qpos(torch.tensor([[arm + 1.0, knob - 1.0]], dtype=torch.float32))
    after = sim.object_poses()["crank_knob"]
    np.testing.assert_allclose(after.matrix[:3, :3], before, atol=1e-4)
    centre = sim.object_poses()["crank_base"].translation[:2]
    assert abs(np.linalg.norm(after.translation[:2] - centre) - sim.env.crank_radius) < 1e-3


def test_drawer_put_needs_the_cube_inside_and_the_drawer_shut(sim):
    from mani_skill.utils.structs.pose import Pose

    sim.reset(_spec("drawer-put"), seed=5)
    env = sim.env
    assert not sim.success()  # shut, but the cube is on the table
    low, high = env.drawer_floor_local()
    drawer = env.drawer.pose.to_transformation_matrix()[0].cpu().numpy()
    inside = (drawer @ np.append([(low[0] + high[0]) / 2, 0.0, low[2] + 0.021], 1.0))[:3]
    env.cube.set_pose(Pose.create_from_pq(p=torch.tensor(inside[None], dtype=torch.float32)))
    assert sim.success()
    env.cabinet_articulation.set_qpos(torch.tensor([[0.5 * env.drawer_travel]]))  # left half open
    assert not sim.success()


@pytest.mark.parametrize("task", sorted(EXPERT_SEEDS))
def test_the_camera_sees_every_object(sim, task):
    spec = _spec(task)
    for seed in (0, 10000):  # a demo's scene and an evaluation episode's
        obs = sim.reset(spec, seed)
        for name in spec.objects:
            assert len(obs.clouds.get(name, ())) >= sim.config.camera.min_points, f"{task} seed {seed}: {name}"


@pytest.mark.parametrize("task", sorted(EXPERT_SEEDS))
def test_the_expert_succeeds_with_a_demo_per_subtask(sim, task):
    spec = _spec(task)
    for seed in EXPERT_SEEDS[task]:
        demo = sim.expert_demo(spec, seed)
        assert demo.success, f"{task} seed {seed}: {demo.meta.get('expert_failure', 'task check failed')}"
        ends = demo.subtask_ends
        assert len(ends) == len(spec.subtasks) and ends == sorted(ends)
        for sub, t in zip(spec.subtasks, ends):
            assert demo.gripper_closed[t] != demo.gripper_closed[t + 1], (sub.instruction, t)
        assert len(demo.observations) == len(spec.subtasks) + 1
    if task == "crank-turn":  # the knob comes back round to where it started: the path is the task
        knob = demo.object_poses["crank_knob"]
        start, end = knob[ends[0]].translation, knob[ends[1]].translation
        # the expert goes 25-50 deg past the turn: the knob ends less than 60 deg on from its start
        assert np.linalg.norm(end - start) < 2 * sim.env.crank_radius * np.sin(np.radians(30))
        assert float(sim.env.evaluate()["turned"][0]) >= 2 * np.pi
