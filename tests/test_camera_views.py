"""The front camera sees every task object on the episodes it is used on: every object shows
enough points in the first view and nearly all of its model projects into the image. The tasks
whose objects the standard view missed, and that place the camera themselves, are checked over
100 seeds (the first demo seeds and the 25 x 3 evaluation seeds); the others over 13 of them (a
reset renders a frame: 100 seeds of every task would take minutes of the suite)."""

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
PLACED = {"peg-insertion", "plug-charger", "poke-cube", "crank-turn"}  # their own camera placements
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


@pytest.mark.parametrize("task_name", TASKS)
def test_every_task_object_is_seen_on_100_seeds(sim, task_name):
    from foci_core.plugins.registry import get_registry

    task = get_registry().task(task_name).spec
    missed = []
    for seed in SEEDS if task_name in PLACED else SEEDS[::8]:
        obs = sim.reset(task, seed)
        cam = obs.camera
        for name in task.objects:
            local = cam.extrinsics.inv().apply(_model_points(sim, task, name, obs.object_poses[name]))
            uv = local[:, :2] / local[:, 2:] * np.diag(cam.intrinsics)[:2] + cam.intrinsics[:2, 2]
            inside = np.mean(
                (local[:, 2] > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < cam.width) & (uv[:, 1] >= 0) & (uv[:, 1] < cam.height)
            )
            points = len(obs.clouds.get(name, ()))
            if points < MIN_POINTS or inside < MIN_INSIDE:
                missed.append(f"seed {seed}: {name} ({points} points, {100 * inside:.0f}% in view)")
    assert not missed, f"{task_name}: {len(missed)} misses, e.g. {missed[:3]}"
