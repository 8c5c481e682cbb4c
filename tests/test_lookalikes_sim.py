"""The `lookalike_distractors` perturbation: loose copies of a task object's shape in another
colour, or of its colour in another shape, drawn by the episode seed and recorded in the
episode's notes; and `model-search` does not take one for the task object."""

from __future__ import annotations

import colorsys

import numpy as np
import pytest
from scipy.spatial import cKDTree

pytestmark = pytest.mark.sim

LOOKALIKES = 3


@pytest.fixture(scope="module")
def simulator():
    from foci_maniskill.config import ManiSkillConfig
    from foci_maniskill.simulator import ManiSkillSimulator

    sim = ManiSkillSimulator(ManiSkillConfig(perturbations={"lookalike_distractors": LOOKALIKES}))
    yield sim
    sim.close()


def _spec(name):
    from foci_core.plugins.registry import get_registry

    return get_registry().task(name).spec


def _hue(rgb) -> float:
    return colorsys.rgb_to_hsv(*np.clip(rgb[:3], 0.0, 1.0))[0]


def test_lookalikes_copy_a_task_object_repeat_by_seed_and_are_recorded(simulator):
    from foci_maniskill.appearance import body_materials, entity_of
    from foci_maniskill.lookalikes import LOOKALIKE_PREFIX

    spec = _spec("stack-cube")
    simulator.reset(spec, seed=4)
    notes = simulator.episode_notes()["lookalikes"]
    assert [r["same"] for r in notes] == ["shape", "colour", "shape"]
    actors = {n: a for n, a in simulator.env.scene.actors.items() if n.startswith(LOOKALIKE_PREFIX)}
    assert sorted(actors) == sorted(r["name"] for r in notes)
    cubes = {n: simulator.object_mesh(n) for n in spec.objects}
    for record in notes:
        actor = actors[record["name"]]
        xyz = actor.pose.raw_pose[0, :3].numpy()
        np.testing.assert_allclose(xyz[:2], record["xy"], atol=2e-3)  # it stands where recorded
        assert -0.3 < xyz[0] < 0.3 and abs(xyz[1]) < 0.4, record  # on the work area
        own = np.asarray(body_materials(entity_of(simulator._actor(record["like"])))[0].base_color)
        paint = np.asarray(body_materials(entity_of(actor))[0].base_color)
        if record["same"] == "shape":  # the cube's shape, a hue far from the cube's
            assert record["shape"] == "copy"
            assert abs(xyz[2] - np.ptp(cubes[record["like"]].vertices[:, 2]) / 2) < 3e-3  # standing on the table
            turn = abs(_hue(paint) - _hue(own))
            assert min(turn, 1.0 - turn) >= 0.25, record
        else:  # the cube's colour, another shape
            assert record["shape"] == "sphere"
            np.testing.assert_allclose(paint[:3], own[:3], atol=1e-6)
    # the same seed draws the same look-alikes again, after another episode
    simulator.reset(spec, seed=5)
    assert simulator.episode_notes()["lookalikes"] != notes
    simulator.reset(spec, seed=4)
    assert simulator.episode_notes()["lookalikes"] == notes


@pytest.mark.parametrize("task_name", ["stack-cube", "place-sphere"])
def test_model_search_passes_over_lookalikes(simulator, task_name):
    from foci_core.parts.privileged import GT_MASKS, granted, privileged
    from foci_core.plugins.registry import get_registry
    from foci_core.types import RobotState

    spec = _spec(task_name)
    grounding = get_registry().build("grounding", "model-search")
    for seed in (0, 1):
        obs = simulator.reset(spec, seed)
        lookalikes = simulator.episode_notes()["lookalikes"]
        frame = obs.frame
        with granted({GT_MASKS}), privileged(GT_MASKS):  # scoring only
            truth, _, _ = frame.segmentation.read()
        robot = RobotState(
            obs.qpos, obs.tcp_pose, obs.gripper_closed, simulator.robot_description(), simulator.robot_base_pose()
        )
        models = {n: simulator.object_mesh(n) for n in spec.objects}
        grounding.begin_episode(seed)
        found = grounding.ground(frame, robot, spec, models)
        tree = cKDTree(frame.points)
        for name in spec.objects:
            _, index = tree.query(found.clouds[name], k=1)
            index = np.unique(index)
            iou = len(np.intersect1d(index, truth[name])) / len(np.union1d(index, truth[name]))
            assert iou >= 0.8, f"{task_name} seed {seed}: {name} IoU {iou:.2f}"
        on_table = frame.points[:, 2] > 0.005
        for record in lookalikes:
            near = np.linalg.norm(frame.points[:, :2] - record["xy"], axis=1) < 0.03
            assert (near & on_table).sum() > 20, f"the camera does not see {record}"  # so the check below can fail
            for name in spec.objects:
                taken = np.linalg.norm(found.clouds[name][:, :2] - record["xy"], axis=1) < 0.03
                assert not taken.any(), f"{task_name} seed {seed}: {name} took look-alike {record}"
