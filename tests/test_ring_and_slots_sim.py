"""ring-on-hook and either-slot (plugins/foci_maniskill/ring_hook.py, two_slots.py) on the real
simulator: each expert succeeds, the camera sees every object, the success checks say what
they claim, a ring moved straight to where it hangs meets the hook on the way (while the
expert's way, over the tip, along the arm, down, does not), and the first five demo seeds of
either-slot fill both slots."""

from __future__ import annotations

import fcl
import numpy as np
import pytest

from tests.conftest import simulator_or_skip

pytestmark = pytest.mark.sim

TASKS = ["ring-on-hook", "either-slot"]
MIN_POINTS, MIN_INSIDE = 20, 0.9  # as tests/test_camera_views.py


@pytest.fixture(scope="module")
def sim():
    return simulator_or_skip(TASKS)


def _spec(name):
    from foci_core.plugins.registry import get_registry

    return get_registry().task(name).spec


def _teleport(actor, pose: np.ndarray) -> None:
    import torch
    from mani_skill.utils.structs.pose import Pose
    from transforms3d.quaternions import mat2quat

    actor.set_pose(
        Pose.create_from_pq(
            p=torch.tensor(pose[None, :3, 3], dtype=torch.float32),
            q=torch.tensor(mat2quat(pose[:3, :3])[None], dtype=torch.float32),
        )
    )
    actor.set_linear_velocity(torch.zeros((1, 3)))
    actor.set_angular_velocity(torch.zeros((1, 3)))


@pytest.mark.parametrize("task", TASKS)
def test_the_expert_succeeds(sim, task):
    spec = _spec(task)
    for seed in (0, 1):
        demo = sim.expert_demo(spec, seed)
        assert demo.success, f"{task} seed {seed}: {demo.meta.get('expert_failure', 'the task check failed')}"


@pytest.mark.parametrize("task", TASKS)
def test_the_camera_sees_every_object(sim, task):
    spec = _spec(task)
    missed = []
    for seed in (0, 10000, 10037):  # a demo seed and two evaluation seeds (100 in benchmarks)
        obs = sim.reset(spec, seed)
        cam = obs.camera
        for name in spec.objects:
            local = cam.extrinsics.inv().apply(obs.object_poses[name].apply(sim.object_mesh(name).vertices))
            uv = local[:, :2] / local[:, 2:] * np.diag(cam.intrinsics)[:2] + cam.intrinsics[:2, 2]
            inside = np.mean(
                (local[:, 2] > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < cam.width) & (uv[:, 1] >= 0) & (uv[:, 1] < cam.height)
            )
            if len(obs.clouds.get(name, ())) < MIN_POINTS or inside < MIN_INSIDE:
                missed.append(f"seed {seed}: {name}")
    assert not missed, missed


def _fcl(mesh, pose: np.ndarray) -> fcl.CollisionObject:
    from foci_core.geometry.se3 import Pose
    from foci_core.types import CollisionObject
    from foci_planning.geometry import obstacle_shape

    shape = obstacle_shape(CollisionObject("x", Pose(pose), mesh))
    obj = shape.make_object()
    obj.setTransform(fcl.Transform(pose[:3, :3], pose[:3, 3]))
    return obj


def _straight(start: np.ndarray, end: np.ndarray, step: float = 0.001) -> list[np.ndarray]:
    """Poses along the straight line (slerp for the rotation) from `start` to `end`."""
    from foci_core.geometry.se3 import Pose

    a, b = Pose(start), Pose(end)
    n = max(2, int(np.ceil(float(a.distance(b)[0]) / step)))
    return [np.asarray(a.interpolate(b, t).matrix, float) for t in np.linspace(0.0, 1.0, n + 1)]


def _hits(ring_mesh, hook: fcl.CollisionObject, poses: list[np.ndarray]) -> int:
    return sum(fcl.collide(_fcl(ring_mesh, p), hook, fcl.CollisionRequest(), fcl.CollisionResult()) > 0 for p in poses)


def test_a_straight_move_to_the_hanging_pose_meets_the_hook(sim):
    from foci_maniskill import ring_hook as rh

    spec = _spec("ring-on-hook")
    for seed in (3, 10011):
        obs = sim.reset(spec, seed)
        hook_pose = obs.object_poses["hook"].matrix
        hook = _fcl(sim.object_mesh("hook"), hook_pose)
        ring_mesh = sim.object_mesh("ring")

        def at(local_point, rotation=None, hook_pose=hook_pose):
            m = np.eye(4)
            m[:3, :3] = hook_pose[:3, :3] @ (rotation if rotation is not None else np.eye(3))
            m[:3, 3] = (hook_pose @ np.append(local_point, 1.0))[:3]
            return m

        # hanging: the ring's axis along the arm, its top bar 1 mm above the arm
        upright = np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])  # ring z along the hook's x
        hang = at(rh.hanging_center_local() + [0, 0, 0.001], upright)
        lifted = obs.object_poses["ring"].matrix.copy()
        lifted[2, 3] += 0.12
        starts = {
            "from where the hand lifts it": lifted,
            "from above": at(rh.hanging_center_local() + [0, 0, 0.15], upright),
            "along the arm, from beyond the tip": at(rh.hanging_center_local() + [0.1, 0, 0.001], upright),
        }
        assert _hits(ring_mesh, hook, [hang]) == 0, "the hanging pose itself collides"
        for what, start in starts.items():
            assert _hits(ring_mesh, hook, [start]) == 0, what
            assert _hits(ring_mesh, hook, _straight(start, hang)) > 0, f"seed {seed}: a straight move {what} is free"
        # the way the task means: beyond the tip and high, in along the arm, down
        over = rh.hanging_center_local()[0], 0.0, rh.HOOK_ARM_HEIGHT + rh.HOOK_TIP_RISE / 2
        beyond = at([rh.HOOK_ARM_LENGTH + 0.06, 0.0, over[2]], upright)
        above = at(list(over), upright)
        way = _straight(beyond, above) + _straight(above, hang)
        assert _hits(ring_mesh, hook, way) == 0


def test_ring_success_needs_the_ring_hanging_on_the_arm(sim):
    from foci_maniskill import ring_hook as rh

    sim.reset(_spec("ring-on-hook"), seed=2)
    env = sim.env
    assert not sim.success()  # flat on the table
    hook = env.hook.pose.to_transformation_matrix()[0].numpy()
    hang = np.eye(4)
    hang[:3, :3] = hook[:3, :3] @ np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])
    hang[:3, 3] = (hook @ np.append(rh.hanging_center_local() + [0, 0, 0.002], 1.0))[:3]
    _teleport(env.ring, hang)
    from foci_core.types import JointTrajectory

    hold = sim.commanded_qpos()
    sim.execute(JointTrajectory(np.repeat(hold[None], 15, 0), np.zeros(15, bool), sim.dt))
    assert sim.success(), "a ring let down onto the arm hangs there"
    beside = hang.copy()
    beside[:3, 3] += hook[:3, 1] * 0.1  # the same height, 10 cm to the arm's side: not around it
    _teleport(env.ring, beside)
    assert not sim.success()


def test_either_slot_success_and_the_middle_between_the_slots(sim):
    from foci_maniskill import two_slots as ts

    spec = _spec("either-slot")
    sim.reset(spec, seed=4)
    env = sim.env
    assert not sim.success()
    slots = env.slots.pose.to_transformation_matrix()[0].numpy()
    for local, inside in (
        (ts.slot_centres_local()[0], True),
        (ts.slot_centres_local()[1], True),
        (np.zeros(3), False),
    ):  # the average of the two: on the wall between them
        goal = slots.copy()
        goal[:3, 3] = (slots @ np.append(local + [0, 0, ts.BLOCK_HALF[2] + (0 if inside else ts.WALL_HEIGHT)], 1.0))[:3]
        _teleport(env.block, goal)
        assert sim.success() == inside, local


def test_the_first_five_either_slot_demos_use_both_slots(sim):
    spec = _spec("either-slot")
    choices = []
    for seed in range(5):
        sim.reset(spec, seed)
        choices.append(sim.env.expert_choice < 0.5)
    assert any(choices) and not all(choices), choices
