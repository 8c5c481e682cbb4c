"""The front camera sees every task object on the episodes it is used on: nearly all of each
object's model projects into the image on 100 seeds of every task (the first demo seeds and the
25 x 3 evaluation seeds; the scene placed without its picture, `place_scene`), and every object
shows enough points in the rendered first view on every 16th of them (the picture is most of a
reset's time: rendering all 100 seeds of every task would take minutes of the suite; what the
renders add to the projection is what hides an object, and 7 views a task, demo and evaluation
seeds of every run, show that)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import simulator_or_skip

pytestmark = [pytest.mark.sim, pytest.mark.slow]

TASKS = [
    "stack-cube",
    "place-sphere",
    "stack-pyramid",
    "peg-insertion",
    "plug-charger",
    "pull-cube-tool",
    "poke-cube",
    "open-drawer",
    "turn-tap",
    "crank-turn",
    "drawer-put",
]
SEEDS = list(range(25)) + list(range(10000, 10075))  # demos, then the 25 x 3 evaluation episodes
MIN_POINTS = 20
MIN_INSIDE = 0.9  # share of the model's points that project into the image


@pytest.fixture(scope="module")
def sim():
    return simulator_or_skip(TASKS)  # the session's warm simulator: not closed here


def _model_points(sim, task, name, pose):
    if name in task.markers:  # a goal target drawn on the table: its rim
        radius = float(getattr(sim.env, "goal_radius", 0.05))
        angles = np.linspace(0, 2 * np.pi, 32, endpoint=False)
        return pose.translation + np.stack([radius * np.cos(angles), radius * np.sin(angles), 0 * angles], 1)
    return pose.apply(sim.object_mesh(name).vertices)


def _share_in_view(camera, points: np.ndarray) -> float:
    local = camera.extrinsics.inv().apply(points)
    uv = local[:, :2] / local[:, 2:] * np.diag(camera.intrinsics)[:2] + camera.intrinsics[:2, 2]
    inside = (
        (local[:, 2] > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < camera.width) & (uv[:, 1] >= 0) & (uv[:, 1] < camera.height)
    )
    return float(np.mean(inside))


@pytest.mark.parametrize("task_name", TASKS)
def test_every_task_object_is_seen_on_100_seeds(sim, task_name):
    from foci_core.plugins.registry import get_registry

    task = get_registry().task(task_name).spec
    rendered = set(SEEDS[::16])
    missed = []
    for seed in SEEDS:
        if seed in rendered:
            obs = sim.reset(task, seed)
            camera, poses, clouds = obs.camera, obs.object_poses, obs.clouds
        else:
            sim.place_scene(task, seed)
            camera, poses, clouds = sim.camera_info(), sim.object_poses(), None
        for name in task.objects:
            inside = _share_in_view(camera, _model_points(sim, task, name, poses[name]))
            points = MIN_POINTS if clouds is None else len(clouds.get(name, ()))
            if points < MIN_POINTS or inside < MIN_INSIDE:
                missed.append(f"seed {seed}: {name} ({points} points, {100 * inside:.0f}% in view)")
    assert len(rendered) >= 7
    assert not missed, f"{task_name}: {len(missed)} misses, e.g. {missed[:3]}"


def test_a_placed_scene_is_the_reset_one_without_its_picture(sim):
    """`place_scene` stands in for `reset` above: the same poses and camera for a seed."""
    from foci_core.plugins.registry import get_registry

    task = get_registry().task("peg-insertion").spec
    obs = sim.reset(task, 10003)
    sim.place_scene(task, 10004)
    moved = sim.object_poses()
    sim.place_scene(task, 10003)
    for name, pose in sim.object_poses().items():
        np.testing.assert_allclose(pose.matrix, obs.object_poses[name].matrix, atol=1e-6)
    assert not np.allclose(moved["peg"].matrix, obs.object_poses["peg"].matrix)
    np.testing.assert_allclose(sim.camera_info().extrinsics.matrix, obs.camera.extrinsics.matrix, atol=1e-9)
