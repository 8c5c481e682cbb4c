"""Objects of another size than their models: under `object_scale` a policy gets the shipped
models (`object_models: instance`, the per-episode scaled one, is the named upper bound), and
the `registration` estimator with `fit_scale` finds the scale from the camera; the functional
frame of the fitted model is the scaled object's."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

pytestmark = pytest.mark.sim

SCALES = [0.75, 1.25]


def _sim(**perturbations):
    from foci_maniskill.config import ManiSkillConfig
    from foci_maniskill.simulator import ManiSkillSimulator

    return ManiSkillSimulator(ManiSkillConfig(perturbations={"object_scale": SCALES, **perturbations}))


def _spec(name):
    from foci_core.plugins.registry import get_registry

    return get_registry().task(name).spec


@pytest.fixture(scope="module")
def simulator():
    sim = _sim()
    yield sim
    sim.close()


def test_policies_get_the_shipped_models_and_the_instance_is_the_upper_bound(simulator):
    spec = _spec("stack-cube")
    simulator.reset(spec, seed=4)
    scale = simulator.env.object_scale
    assert abs(scale - 1.0) > 0.05  # the seed draws a size the model does not have
    shipped = np.ptp(simulator.object_mesh("cube_a").vertices, axis=0)
    np.testing.assert_allclose(shipped, 0.04, atol=1e-6)  # StackCube's 2 cm half edge, as shipped
    truth = [o for o in simulator.collision_objects() if o.name == "cube_a"][0]  # privileged: the real cube
    np.testing.assert_allclose(np.ptp(truth.mesh.vertices, axis=0), 0.04 * scale, atol=1e-6)
    instance = _sim(object_models="instance")
    try:
        instance.reset(spec, seed=4)
        np.testing.assert_allclose(np.ptp(instance.object_mesh("cube_a").vertices, axis=0), 0.04 * scale, atol=1e-6)
    finally:
        instance.close()


@pytest.mark.parametrize(("task_name", "seed"), [("stack-cube", 1), ("stack-cube", 3), ("peg-insertion", 4)])
def test_registration_fits_the_scale_and_the_functional_frame(simulator, task_name, seed):
    from foci_core.geometry.symmetry import pose_error
    from foci_core.plugins.registry import get_registry
    from foci_core.types import RobotState

    registry = get_registry()
    spec = _spec(task_name)
    grounding = registry.build("grounding", "model-search", {"model_scales": [0.7, 1.3]})
    estimator = registry.build("pose_estimator", "registration", {"fit_scale": True})
    rigid = registry.build("pose_estimator", "registration")
    obs = simulator.reset(spec, seed)
    scale = simulator.env.object_scale
    assert abs(scale - 1.0) > 0.04
    robot = RobotState(
        obs.qpos, obs.tcp_pose, obs.gripper_closed, simulator.robot_description(), simulator.robot_base_pose()
    )
    models = {n: simulator.object_mesh(n) for n in spec.objects}
    grounding.begin_episode(seed)
    found = grounding.ground(obs.frame, robot, spec, models)
    grounded = replace(obs, clouds=found.clouds, colors=found.colors, robot_cloud=found.robot_cloud)
    for name in spec.objects:
        estimate = estimator.estimate(grounded, name, models[name])
        assert abs(estimate.info["scale"] / scale - 1.0) < 0.03, f"{name}: {estimate.info['scale']:.3f} vs {scale}"
        truth = obs.object_poses[name]  # its functional frame where the task has one (the box's hole)
        symmetry = spec.symmetries.get(name, "none")
        t, r = (float(np.ravel(x)[0]) for x in pose_error(estimate.pose, truth, symmetry))
        assert t < 0.003 and r < 3.0, f"{name}: {1000 * t:.1f} mm, {r:.1f} deg"
        if name in spec.frames:  # the shipped model's frame is off by the scale, the fitted one's not
            t_rigid = float(
                np.ravel(pose_error(rigid.estimate(grounded, name, models[name]).pose, truth, symmetry)[0])[0]
            )
            assert t_rigid > t
