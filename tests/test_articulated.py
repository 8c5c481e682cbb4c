"""The articulated tasks (open-drawer, turn-tap): their success checks track the joint, and a
seed fixes the scene."""

from __future__ import annotations

import numpy as np
import pytest
import torch

pytestmark = pytest.mark.sim

TASKS = ["open-drawer", "turn-tap"]


@pytest.fixture(scope="module")
def sim(maniskill):
    return maniskill


def _spec(name):
    from foci_core.plugins.registry import get_registry

    return get_registry().task(name).spec


def _articulation(env):
    return env.cabinet_articulation if hasattr(env, "cabinet_articulation") else env.tap


def _set_joint(env, value: float) -> None:
    art = _articulation(env)
    art.set_qpos(torch.tensor([[value]], dtype=torch.float32))
    art.set_qvel(torch.zeros((1, 1)))


@pytest.mark.parametrize("task", TASKS)
def test_success_needs_the_joint_moved_past_the_threshold(sim, task):
    from foci_maniskill import articulated as art

    sim.reset(_spec(task), seed=4)
    env = sim.env
    assert not sim.success()
    start = float(_articulation(env).get_qpos()[0, 0])
    if task == "open-drawer":
        opening = art.DRAWER_SUCCESS_FRACTION * art.DRAWER_TRAVEL
        below, above = opening - 0.01, opening + 0.01
    else:
        below, above = start + art.TAP_SUCCESS_TURN - 0.05, start + art.TAP_SUCCESS_TURN + 0.05
    _set_joint(env, below)
    assert not sim.success()
    _set_joint(env, above)
    assert sim.success()
    if task == "turn-tap":  # the wrong way round does not count
        _set_joint(env, start - 0.3)
        assert not sim.success()


@pytest.mark.parametrize("task", TASKS)
def test_same_seed_same_scene(sim, task):
    spec = _spec(task)
    a = sim.reset(spec, seed=7)
    q_a = _articulation(sim.env).get_qpos().numpy().copy()
    other = sim.reset(spec, seed=8)
    b = sim.reset(spec, seed=7)
    q_b = _articulation(sim.env).get_qpos().numpy()
    np.testing.assert_allclose(q_a, q_b)
    for name in spec.objects:
        assert a.object_poses[name].allclose(b.object_poses[name], atol=1e-6)
        np.testing.assert_allclose(a.clouds[name], b.clouds[name])
    moved = [not a.object_poses[n].allclose(other.object_poses[n], atol=1e-3) for n in spec.objects]
    assert all(moved), "another seed should place the articulation elsewhere"


@pytest.mark.parametrize("task", TASKS)
def test_objects_are_links_of_one_fixed_articulation(sim, task):
    from mani_skill.utils.structs.link import Link

    spec = _spec(task)
    sim.reset(spec, seed=2)
    art = _articulation(sim.env)
    assert bool(art.fixed_root_link.all())  # the cabinet / tap base cannot be pushed away
    links = [sim._actor(n) for n in spec.objects]
    assert all(isinstance(link, Link) for link in links)
    assert {link.name for link in links} <= set(art.links_map)
    # Standing on the table: the lowest point of each object is at the table's top (z = 0).
    for name in spec.objects:
        mesh = sim.object_mesh(name)
        pose = sim.object_poses()[name]
        assert pose.apply(mesh.vertices)[:, 2].min() > -1e-3
