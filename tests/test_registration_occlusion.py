"""Registration of mostly hidden objects: a drawer inside its open-fronted cabinet, of which the
camera sees only the front and the handle (plane hypotheses), and a cabinet whose view looks the
same upside down (the upright tie-break). Synthetic ray-cast scenes need no simulator; the
rendered open-drawer scenes are skipped where the simulator is missing.
"""

from __future__ import annotations

import numpy as np
import pytest

from foci_core.geometry.se3 import Pose
from foci_core.geometry.symmetry import pose_error
from foci_core.plugins.registry import get_registry
from foci_perception.config import RegistrationConfig
from foci_perception.registration import RegistrationEstimator
from foci_perception.registration.levels import build_level
from foci_perception.registration.planes import model_faces, scene_planes
from foci_perception.synthetic import _box, look_at_camera, merge_meshes, synthetic_observation
from tests.conftest import simulator_or_skip

CAMERA = look_at_camera([0.55, 0.0, 0.5], [-0.05, 0.0, 0.05], 320, 240, np.radians(55))

# An open-fronted cabinet (frame at the bottom centre, +x out of the front) and its drawer: a
# tray, a front plate and a bar handle on two posts, the sizes of the open-drawer task.
D, W, H, T, GAP = 0.12, 0.13, 0.14, 0.012, 0.005


def cabinet_mesh():
    return merge_meshes(
        [
            _box((D, W, T / 2), (0, 0, T / 2)),
            _box((D, W, T / 2), (0, 0, H - T / 2)),
            _box((D, T / 2, H / 2 - T), (0, W - T / 2, H / 2)),
            _box((D, T / 2, H / 2 - T), (0, -(W - T / 2), H / 2)),
            _box((T / 2, W - T, H / 2 - T), (-D + T / 2, 0, H / 2)),
        ]
    )


def drawer_mesh():
    inner, z0, z1, front, back = W - T - GAP, T + GAP, H - T - GAP, 0.012, -D + T + GAP
    tray_h, mid, half_len = 0.7 * (z1 - z0), (back + D - front) / 2, (D - front - back) / 2
    parts = [_box((half_len, inner, 0.004), (mid, 0, z0 + 0.004))]
    parts += [_box((half_len, 0.004, tray_h / 2), (mid, s * (inner - 0.004), z0 + tray_h / 2)) for s in (1, -1)]
    parts += [
        _box((0.004, inner - 0.008, tray_h / 2), (back + 0.004, 0, z0 + tray_h / 2)),
        _box((front / 2, inner, (z1 - z0) / 2), (D - front / 2, 0, (z0 + z1) / 2)),
        _box((0.01, 0.065, 0.01), (D + 0.075, 0, H - 0.02)),
    ]
    parts += [_box((0.0325, 0.007, 0.007), (D + 0.0325, s * 0.05, H - 0.02)) for s in (1, -1)]
    return merge_meshes(parts)


def drawer_scene(seed: int):
    """Cabinet and drawer placed as the open-drawer task places them, front turned towards the
    camera by 20-45 deg, drawer 0-1.5 cm open; 1 mm depth noise."""
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(-0.15, -0.09), rng.uniform(0.28, 0.33)
    yaw = -np.pi / 2 + np.radians(rng.uniform(20, 45))
    cabinet = Pose.from_rt(Pose.from_axis_angle(np.array([0.0, 0.0, yaw])).rotation, [x, y, 0.0])
    drawer = cabinet @ Pose.from_rt(None, [rng.uniform(0.0, 0.015), 0.0, 0.0])
    meshes = {"cabinet": cabinet_mesh(), "drawer": drawer_mesh()}
    obs = synthetic_observation(
        {"cabinet": (meshes["cabinet"], cabinet), "drawer": (meshes["drawer"], drawer)}, CAMERA, 0.001, rng
    )
    return obs, meshes


def test_model_faces_and_scene_planes_of_a_box():
    mesh = _box((0.05, 0.03, 0.02))
    rng = np.random.default_rng(0)
    from foci_core.perception.pointcloud import sample_surface

    points, normals = sample_surface(mesh, 4000, rng)
    faces = model_faces(points, normals, 0.004)
    assert len(faces) == 6
    assert np.allclose(faces[0].extent, [0.1, 0.06], atol=0.005)  # the two 10 x 6 cm faces first
    assert abs(abs(faces[0].normal[2]) - 1) < 1e-6 and abs(abs(faces[0].axis[0]) - 1) < 1e-3
    # Seen from above, the top face is the dominant plane, its normal towards the camera.
    top = points[points[:, 2] > 0.0199]
    planes = scene_planes(build_level(top + rng.normal(0, 3e-4, top.shape), 0.004, camera=np.array([0, 0, 1.0])))
    assert len(planes) >= 1 and planes[0].normal[2] > 0.99
    assert np.allclose(planes[0].centre, [0, 0, 0.02], atol=0.004)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_drawer_inside_its_cabinet_is_recovered_from_its_front(seed):
    obs, meshes = drawer_scene(seed)
    assert len(obs.clouds["drawer"]) > 300
    est = RegistrationEstimator().estimate(obs, "drawer", meshes["drawer"])
    trans, rot = pose_error(est.pose, obs.object_poses["drawer"], "none")
    assert trans < 0.005 and np.degrees(rot) < 3.0, f"seed {seed}: {trans * 1000:.1f} mm, {np.degrees(rot):.1f} deg"


def test_without_plane_hypotheses_the_drawer_is_lost():
    # What the plane hypotheses add: the same scenes fail without them (the front alone gives
    # few features and its centroid is far from the hidden tray's).
    failures = 0
    for seed in (0, 1, 2):
        obs, meshes = drawer_scene(seed)
        est = RegistrationEstimator(RegistrationConfig(plane_faces=0)).estimate(obs, "drawer", meshes["drawer"])
        trans, rot = pose_error(est.pose, obs.object_poses["drawer"], "none")
        failures += trans > 0.01 or np.degrees(rot) > 10
    assert failures >= 2


@pytest.mark.parametrize("seed", [2, 4, 5])
def test_cabinet_comes_out_upright(seed):
    # Upside down about its box centre the open-fronted cabinet is the same shape; of such ties
    # the upright pose is taken. These seeds come out upside down without the tie-break.
    obs, meshes = drawer_scene(seed)
    est = RegistrationEstimator().estimate(obs, "cabinet", meshes["cabinet"])
    trans, rot = pose_error(est.pose, obs.object_poses["cabinet"], "none")
    assert est.pose.rotation[2, 2] > 0.99
    assert trans < 0.005 and np.degrees(rot) < 3.0, f"seed {seed}: {trans * 1000:.1f} mm, {np.degrees(rot):.1f} deg"
    tied = RegistrationEstimator(RegistrationConfig(upright_margin=0)).estimate(obs, "cabinet", meshes["cabinet"])
    assert tied.pose.rotation[2, 2] < 0  # what the tie-break decides


# ----------------------------------------------------------------------------- rendered


@pytest.fixture(scope="module")
def simulator():
    return simulator_or_skip(["open-drawer"])


@pytest.mark.sim
@pytest.mark.slow
def test_rendered_drawer_pose_is_recovered(simulator):
    registry = get_registry()
    task = registry.task("open-drawer").spec
    estimator = registry.build("pose_estimator", "registration")
    for seed in (0, 5):
        obs = simulator.reset(task, seed)
        est = estimator.estimate(obs, "drawer", simulator.object_mesh("drawer"))
        trans, rot = pose_error(est.pose, obs.object_poses["drawer"], task.symmetries.get("drawer", "none"))
        assert trans < 0.005, f"seed {seed}: {trans * 1000:.1f} mm"
        assert np.degrees(rot) < 3.0, f"seed {seed}: {np.degrees(rot):.1f} deg"
