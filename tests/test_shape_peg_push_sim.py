"""The path suite's shape-sort, lift-peg-upright and push-t in the simulator: their success checks
read what the task asks (the piece inside the sorter, not on its lid; the T over its goal), the
camera sees every object, and the scripted experts succeed."""

from __future__ import annotations

import numpy as np
import pytest
import torch

pytestmark = pytest.mark.sim

EXPERT_SEEDS = {"shape-sort": [0, 3], "lift-peg-upright": [1, 2], "push-t": [7, 12]}
MIN_POINTS = 20
MIN_INSIDE = 0.9  # share of the model's points (a marker's drawing) that project into the image


@pytest.fixture(scope="module")
def sim(maniskill):
    return maniskill


def _spec(name):
    from foci_core.plugins.registry import get_registry

    return get_registry().task(name).spec


def _set_pose(actor, xyz, yaw=0.0):
    from mani_skill.utils.structs.pose import Pose
    from transforms3d.euler import euler2quat

    actor.set_pose(
        Pose.create_from_pq(
            p=torch.tensor(np.array([xyz]), dtype=torch.float32),
            q=torch.tensor(np.array([euler2quat(0, 0, yaw)]), dtype=torch.float32),
        )
    )


def test_the_piece_counts_only_inside_the_sorter(sim):
    from foci_maniskill.shape_sorter import BOX_HEIGHT, PIECE_HALF_THICKNESS

    sim.reset(_spec("shape-sort"), seed=2)
    env = sim.env
    assert not sim.success()  # on the table beside the sorter
    sorter = sim.body_poses()["sorter"].matrix
    centre = sorter[:3, 3]
    _set_pose(env.piece, centre + [0, 0, BOX_HEIGHT + PIECE_HALF_THICKNESS])  # lying on the lid
    assert not sim.success()
    _set_pose(env.piece, centre + [0, 0, PIECE_HALF_THICKNESS])  # dropped into the box
    assert sim.success()


def test_the_cross_fits_its_hole_only_turned_as_the_hole(sim):
    """Dropped onto the hole turned as the hole it falls in; turned 20 degrees it stays on the lid."""
    from foci_core.types import JointTrajectory
    from foci_maniskill.shape_sorter import BOX_HEIGHT, PIECE_HALF_THICKNESS

    spec = _spec("shape-sort")
    for turn, falls in ((0.0, True), (np.deg2rad(20.0), False)):
        sim.reset(spec, seed=2)
        env = sim.env
        sorter = sim.body_poses()["sorter"].matrix
        hole = (sorter @ np.append(env.cross_hole_local, 1.0))[:3]
        yaw = float(np.arctan2(sorter[1, 0], sorter[0, 0]))
        _set_pose(env.piece, hole + [0, 0, PIECE_HALF_THICKNESS + 0.003], yaw + turn)
        hold = sim.commanded_qpos()
        sim.execute(JointTrajectory(np.repeat(hold[None], 15, 0), np.zeros(15, bool), sim.dt))
        assert sim.success() is falls, f"turned {np.rad2deg(turn):.0f} deg"
        assert bool(sim.body_poses()["cross"].translation[2] < BOX_HEIGHT) is falls


def test_the_t_counts_over_its_goal_only(sim):
    sim.reset(_spec("push-t"), seed=3)
    env = sim.env
    assert not sim.success()  # it starts short of the goal
    goal = sim.body_poses()["goal_tee"].translation
    _set_pose(env.tee, [goal[0], goal[1], 0.021])
    assert sim.success()
    _set_pose(env.tee, [goal[0], goal[1] + 0.02, 0.021])  # 2 cm beyond: a tenth of it off the goal
    assert not sim.success()


def test_the_peg_counts_standing_on_the_coaster_only(sim):
    from mani_skill.utils.structs.pose import Pose
    from transforms3d.euler import euler2mat
    from transforms3d.quaternions import mat2quat

    from foci_maniskill.lift_peg import COASTER_HALF_HEIGHT

    sim.reset(_spec("lift-peg-upright"), seed=3)
    env = sim.env
    assert not sim.success()  # lying
    half = float(env.peg_half_length)
    coaster = sim.body_poses()["coaster"].translation
    # tilted on end from how it lies (turned a quarter about x): its length along z
    tilt = euler2mat(0, -np.pi / 2, 0) @ euler2mat(np.pi / 2, 0, 0)
    standing = torch.tensor(np.array([mat2quat(tilt)]), dtype=torch.float32)

    def stand(x, y, z):
        env.peg.set_pose(Pose.create_from_pq(p=torch.tensor([[x, y, z]], dtype=torch.float32), q=standing))
        return sim.success()

    top = 2 * COASTER_HALF_HEIGHT
    assert stand(coaster[0], coaster[1], top + half)
    assert not stand(coaster[0], coaster[1], top + half + 0.05)  # upright, but held in the air
    assert not stand(coaster[0] + 0.05, coaster[1], half)  # upright on the table beside the coaster


def _model_points(sim, task, name, pose):
    if name in task.markers:  # the goal T drawn on the table: the corners of its two bars
        from foci_maniskill.push_t import goal_outline

        return pose.apply(goal_outline())
    return pose.apply(sim.object_mesh(name).vertices)


@pytest.mark.parametrize("task", sorted(EXPERT_SEEDS))
def test_the_camera_sees_every_object(sim, task):
    spec = _spec(task)
    missed = []
    for seed in EXPERT_SEEDS[task]:
        obs = sim.reset(spec, seed)
        cam = obs.camera
        for name in spec.objects:
            local = cam.extrinsics.inv().apply(_model_points(sim, spec, name, sim.body_poses()[name]))
            uv = local[:, :2] / local[:, 2:] * np.diag(cam.intrinsics)[:2] + cam.intrinsics[:2, 2]
            inside = np.mean(
                (local[:, 2] > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < cam.width) & (uv[:, 1] >= 0) & (uv[:, 1] < cam.height)
            )
            points = len(obs.clouds.get(name, ()))
            if points < MIN_POINTS or inside < MIN_INSIDE:
                missed.append(f"seed {seed}: {name} ({points} points, {100 * inside:.0f}% in view)")
    assert not missed, missed


@pytest.mark.parametrize("task", sorted(EXPERT_SEEDS))
def test_the_expert_succeeds(sim, task):
    spec = _spec(task)
    for seed in EXPERT_SEEDS[task]:
        demo = sim.expert_demo(spec, seed)
        assert demo.success, f"{task} seed {seed}: {demo.meta.get('expert_failure', 'did not succeed')}"
        assert len(demo.subtask_ends) == len(spec.subtasks)
