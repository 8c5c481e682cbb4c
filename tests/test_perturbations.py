"""Robustness perturbations of the `maniskill` simulator: distractors, table height, object
scale, camera pose, depth noise, object colour, table texture, lighting. Each must change the scene the way it
says, the same way for the same seed, and
leave the task solvable."""

from __future__ import annotations

import numpy as np
import pytest
import sapien
import torch

pytestmark = pytest.mark.sim


def _sim(**perturbations):
    from foci_maniskill.config import ManiSkillConfig
    from foci_maniskill.simulator import ManiSkillSimulator

    camera = perturbations.pop("camera", {})
    return ManiSkillSimulator(ManiSkillConfig(perturbations=perturbations, camera=camera))


def _spec(name):
    from foci_core.plugins.registry import get_registry

    return get_registry().task(name).spec


def _distractor_poses(sim):
    from foci_maniskill.perturbations import DISTRACTOR_PREFIX

    return {
        n: a.pose.raw_pose[0, :3].numpy().copy()
        for n, a in sim.env.scene.actors.items()
        if n.startswith(DISTRACTOR_PREFIX)
    }


@pytest.fixture(scope="module")
def cluttered():
    sim = _sim(distractors=4, table_height_offset=0.04, object_colour=True, table_texture=True, lighting=True)
    yield sim
    sim.close()


def test_distractors_stand_clear_of_the_task_and_repeat_by_seed(cluttered):
    spec = _spec("stack-cube")
    obs = cluttered.reset(spec, seed=2)
    first = _distractor_poses(cluttered)
    assert len(first) == 4
    objects = [p.translation for p in obs.object_poses.values()]
    for name, p in first.items():
        assert -0.3 < p[0] < 0.3 and abs(p[1]) < 0.4 and 0.0 < p[2] < 0.08, name  # on the table
        # clearance 10 cm from the task objects' centres (plus the distractor's footprint)
        assert min(np.linalg.norm(p[:2] - o[:2]) for o in objects) > 0.1, name
    # the planner sees them: they are collision objects of the scene
    names = {o.name for o in cluttered.collision_objects()}
    assert set(first) <= names
    cluttered.reset(spec, seed=3)
    moved = _distractor_poses(cluttered)
    assert any(np.linalg.norm(moved[n] - first[n]) > 0.02 for n in first)
    cluttered.reset(spec, seed=2)
    again = _distractor_poses(cluttered)
    for n in first:
        np.testing.assert_allclose(again[n], first[n], atol=1e-6)


def test_table_height_moves_the_robot_base_and_the_expert_still_succeeds(cluttered):
    spec = _spec("stack-cube")
    cluttered.reset(spec, seed=4)
    assert cluttered.robot_base_pose().translation[2] == pytest.approx(-0.04, abs=1e-4)
    demo = cluttered.expert_demo(spec, seed=4)
    assert demo.success, demo.meta.get("expert_failure", "task check failed")


def _look(sim, spec, seed):
    sim.reset(spec, seed=seed)
    shot = sim.observe(with_rgb=True)
    colours = {n: c.astype(float).mean(axis=0) for n, c in shot.colors.items()}
    return shot.rgb, colours, float(np.mean(sim.env.scene.ambient_light))


def test_appearance_changes_by_seed_and_the_object_models_keep_their_shipped_colours(cluttered):
    spec = _spec("stack-cube")
    image, colours, ambient = _look(cluttered, spec, 5)
    image_again, _, _ = _look(cluttered, spec, 5)
    np.testing.assert_array_equal(image_again, image)  # the same seed looks the same
    other_image, other, other_ambient = _look(cluttered, spec, 6)
    for name in ("cube_a", "cube_b"):
        assert np.abs(other[name] - colours[name]).sum() > 30, name  # repainted per episode
    # the shipped cubes are red and green; seen repainted, modelled as shipped
    for name, shipped in (("cube_a", [255, 0, 0]), ("cube_b", [0, 255, 0])):
        model = cluttered.object_mesh(name).vertex_colors
        assert model is not None and (model == shipped).all(), name
    assert ambient != pytest.approx(other_ambient, abs=1e-3)
    assert 0.3 * 0.5 * 0.8 <= ambient <= 0.3 * 1.5 * 1.2  # ManiSkill's 0.3, scaled within the stated ranges
    # the table top: a check pattern of two colours, other colours on another seed
    table, table_other = (picture[-40:, :].reshape(-1, 3).astype(float) for picture in (image, other_image))
    assert np.abs(table.mean(axis=0) - table_other.mean(axis=0)).sum() > 30


def test_camera_offset_moves_the_view_not_the_points():
    spec = _spec("stack-cube")
    plain, shifted = _sim(), _sim(camera_position_offset=(0.0, 0.05, 0.03), camera_rotation_offset_deg=(0.0, 0.0, 4.0))
    try:
        a, b = plain.reset(spec, seed=1), shifted.reset(spec, seed=1)
        offset = b.camera.extrinsics.translation - a.camera.extrinsics.translation
        np.testing.assert_allclose(offset, [0.0, 0.05, 0.03], atol=1e-6)
        for name in spec.objects:
            # a different view of the same object: other pixels, the same surface in the world
            assert not np.array_equal(a.clouds[name].shape, b.clouds[name].shape) or not np.allclose(
                a.clouds[name], b.clouds[name]
            )
            np.testing.assert_allclose(a.clouds[name].mean(0), b.clouds[name].mean(0), atol=0.01)
    finally:
        plain.close()
        shifted.close()


def test_depth_noise_is_seeded_and_of_the_set_size():
    spec = _spec("stack-cube")
    clean, noisy = _sim(), _sim(camera={"depth_noise_std": 0.004})
    try:
        a = clean.reset(spec, seed=1)
        b = noisy.reset(spec, seed=1)
        c = noisy.reset(spec, seed=1)
        for name in spec.objects:
            np.testing.assert_allclose(b.clouds[name], c.clouds[name])  # same seed, same noise
            cam = a.camera.extrinsics.translation
            ra = np.linalg.norm(a.clouds[name] - cam, axis=1)
            rb = np.linalg.norm(b.clouds[name] - cam, axis=1)
            assert len(ra) == len(rb)
            # along each ray, depth moved by noise of about the set standard deviation
            assert 0.5 * 0.004 < np.std(rb - ra) < 2.0 * 0.004
    finally:
        clean.close()
        noisy.close()


def test_bad_perturbation_values_are_refused():
    from pydantic import ValidationError

    from foci_maniskill.config import ManiSkillConfig

    with pytest.raises(ValidationError, match="distractor_half_size"):
        ManiSkillConfig(perturbations={"distractor_half_size": (0.05, 0.01)})
    with pytest.raises(ValidationError, match="table_height_offset"):
        ManiSkillConfig(perturbations={"table_height_offset": 0.5})
    with pytest.raises(ValidationError, match="object_scale"):
        ManiSkillConfig(perturbations={"object_scale": 2.0})
    with pytest.raises(ValidationError, match="object_scale"):
        ManiSkillConfig(perturbations={"object_scale": (1.2, 0.9)})
    with pytest.raises(ValidationError, match="lighting"):
        ManiSkillConfig(perturbations={"lighting": 0.5})  # on or off, not a strength
    with pytest.raises(ValidationError, match="extra"):
        ManiSkillConfig(perturbations={"fog": 0.5})


def _world_min_z(sim, name):
    mesh, pose = sim.object_mesh(name), sim.object_poses()[name]
    return float((mesh.vertices @ pose.matrix[:3, :3].T)[:, 2].min() + pose.translation[2])


def test_object_scale_rebuilds_the_objects_and_the_success_check_uses_it(tmp_path):
    import json

    from foci_core.running.collect import save_collection

    spec = _spec("stack-cube")
    sim = _sim(object_scale=1.25, object_models="instance")  # the episode's own models (the upper bound)
    try:
        demo = sim.expert_demo(spec, seed=3)
        assert demo.success, demo.meta.get("expert_failure", "task check failed")
        assert demo.meta["env_id"] == "FociScaledStackCube-v1"
        assert demo.meta["env_kwargs"] == {"object_scale": 1.25}
        # the file says which env and scale to replay it in, as ManiSkill's replay reads it
        save_collection(tmp_path / "scaled.h5", spec, [demo])
        env_info = json.loads((tmp_path / "scaled.json").read_text())["env_info"]
        assert env_info["env_id"] == "FociScaledStackCube-v1"
        assert env_info["env_kwargs"]["object_scale"] == 1.25
        for name in spec.objects:
            np.testing.assert_allclose(np.ptp(demo.meshes[name].vertices, axis=0), 0.05, atol=1e-6)
        sim.reset(spec, seed=3)
        assert abs(_world_min_z(sim, "cube_a")) < 2e-3  # set down on the table, not sunk into it
        env, b = sim.env, sim.object_poses()["cube_b"].translation
        # cube A on cube B at the scaled height counts, at the shipped 4 cm it does not
        for height, stacked in ((0.05, True), (0.04, False)):
            env.cubeA.set_pose(sapien.Pose(p=[b[0], b[1], b[2] + height]))
            assert sim.success() is stacked, height
    finally:
        sim.close()


def test_object_scale_range_draws_per_episode_and_repeats_by_seed():
    spec = _spec("open-drawer")
    sim = _sim(object_scale=(0.75, 0.85), object_models="instance")
    try:
        scales, extents, handles = {}, {}, {}
        for seed in (0, 1, 0):
            sim.reset(spec, seed)
            scale = sim.env.object_scale
            assert 0.75 <= scale <= 0.85
            assert scales.setdefault(seed, scale) == scale
            extent = np.ptp(sim.object_mesh("cabinet").vertices, axis=0)
            assert extents.setdefault(seed, extent) is extent or np.allclose(extents[seed], extent)
            # The handle (sized to hands, not scaled) in the functional frames the task relates
            # the grasp and the pull to: the drawer's front end, the cabinet's top front edge.
            poses = sim.object_poses()
            handle = sim.body_poses()["drawer"].matrix @ np.append(sim.env.handle_center_local, 1.0)
            opened = float(sim.env.drawer_opening[0]) * sim.env.drawer_axis_local  # reset draws an opening
            handles[seed] = (
                (poses["drawer"].inv().matrix @ handle)[:3],
                (poses["cabinet"].inv().matrix @ handle)[:3] - opened,
            )
        assert scales[0] != scales[1]
        for in_drawer, in_cabinet in zip(handles[0], handles[1]):
            np.testing.assert_allclose(in_drawer, in_cabinet, atol=1e-3)  # the same place at both sizes
        # the cabinet's 14 cm height, scaled; the drawer's success needs 60 % of its scaled travel
        np.testing.assert_allclose(extents[0][2], 0.14 * scales[0], atol=1e-6)
        from foci_maniskill.articulated import DRAWER_SUCCESS_FRACTION, DRAWER_TRAVEL

        needed = DRAWER_SUCCESS_FRACTION * DRAWER_TRAVEL * scales[0]
        art = sim.env.cabinet_articulation
        for opening, opened in ((needed - 0.005, False), (needed + 0.005, True)):
            art.set_qpos(torch.tensor([[opening]], dtype=torch.float32))
            assert sim.success() is opened, opening
    finally:
        sim.close()


@pytest.mark.parametrize("env_id", ["PegInsertionSide-v1", "StackCube-v1"])
def test_scaled_variant_at_scale_one_is_the_shipped_task(env_id):
    """The variants rebuild some tasks' objects themselves; at scale 1 they must match ManiSkill's."""
    from foci_maniskill import backend
    from foci_maniskill.scaled import SCALED_ENV_IDS

    robot = "panda_wristcam" if env_id.startswith("Peg") else "panda"
    shipped = backend.open_env(env_id, robot_uids=robot)
    variant = backend.open_env(SCALED_ENV_IDS[env_id], robot_uids=robot, object_scale=1.0)
    try:
        for env in (shipped, variant):
            env.reset(seed=5)
        a, b = shipped.unwrapped, variant.unwrapped
        for name, actor in a.scene.actors.items():
            np.testing.assert_allclose(
                b.scene.actors[name].pose.raw_pose.numpy(), actor.pose.raw_pose.numpy(), atol=1e-6, err_msg=name
            )
        if env_id.startswith("Peg"):
            np.testing.assert_allclose(b.peg_half_sizes.numpy(), a.peg_half_sizes.numpy())
            np.testing.assert_allclose(b.box_hole_offsets.p.numpy(), a.box_hole_offsets.p.numpy())
        assert bool(a.evaluate()["success"][0]) == bool(b.evaluate()["success"][0])
    finally:
        shipped.close()
        variant.close()


def test_demos_are_recorded_at_the_sizes_demos_simulator_names(tmp_path):
    from foci_core.recipes.recipe import build_recipe
    from foci_core.running.pipeline import Pipeline

    recipe = build_recipe(
        {
            "name": "sizes",
            "tasks": ["stack-cube"],
            "pose_estimator": "gt",
            "demos": {"count": 1, "simulator": {"perturbations": {"object_scale": 0.8, "object_models": "instance"}}},
            "simulator": {"type": "maniskill", "perturbations": {"object_scale": 1.2}},
        },
        "<test>",
    )
    pipeline = Pipeline(recipe, tmp_path / "run")
    pipeline.run(("demos",))
    (demo,) = pipeline.load_demos(_spec("stack-cube"))
    assert demo.meta["env_kwargs"] == {"object_scale": 0.8}
    for name in ("cube_a", "cube_b"):
        np.testing.assert_allclose(np.ptp(demo.meshes[name].vertices, axis=0), 0.032, atol=1e-6)
    assert recipe.parts["simulator"].config.perturbations.object_scale == 1.2  # the evaluation's
