"""Pose estimation, symmetry folding, noise, canonicalisation and pose tracking along a demo.

Registration runs on single-view partial clouds ray-cast from meshes of the task objects' shapes
(occlusion by the table and by the object itself, depth noise): the real registration code on
realistic input, without the simulator. Rendered scenes are in test_perception_sim.py.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from foci_core.errors import FociError
from foci_core.geometry.se3 import Pose, axis_angle_to_matrix
from foci_core.geometry.symmetry import (
    SYMMETRIES,
    SYMMETRY_NAMES,
    equivalent_nearest,
    get_symmetry,
    pose_error,
    rotation_error,
)
from foci_core.parts.privileged import PrivilegedAccessError, grant_part
from foci_core.perception.canonical import canonicalize, canonicalize_observation
from foci_core.perception.tracking import (
    AT_REST,
    CARRIED,
    OBSERVED,
    grasp_intervals,
    mean_pose,
    still_track,
    track_object,
)
from foci_core.plugins.registry import get_registry
from foci_core.types import GRIPPER, Demo, InteractionKind, Observation, PoseEstimate, SubtaskSpec, TaskSpec
from foci_perception.synthetic import look_at_camera, random_resting_pose, shape, synthetic_observation
from tests.box_meshes import boxes

CAMERA = look_at_camera([0.55, 0.0, 0.5], [-0.05, 0.0, 0.05], 200, 150, np.radians(55))


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    return Pose.from_pos_quat(np.zeros(3), q / np.linalg.norm(q), "wxyz").rotation


def observation_with(poses: dict[str, Pose], clouds: dict[str, np.ndarray] | None = None) -> Observation:
    return Observation(
        step=3,
        clouds=clouds or {},
        camera=None,
        tcp_pose=Pose.from_rt(None, [0.1, 0.2, 0.3]),
        gripper_closed=False,
        qpos=np.zeros(7),
        object_poses=poses,
    )


# ----------------------------------------------------------------------------- symmetry


@pytest.mark.parametrize(
    "name,size", [("cube", 24), ("box", 4), ("square-prism-x", 8), ("quarter-turns-x", 4), ("flip-z", 2), ("none", 1)]
)
def test_discrete_symmetries_fold_to_zero_and_have_the_right_size(name, size):
    sym = get_symmetry(name)
    assert len(sym.rotations) == size
    rng = np.random.default_rng(0)
    truth = random_rotation(rng)
    for g in sym.rotations:
        assert rotation_error(truth @ g, truth, name) < 1e-6
    # A rotation outside the group is still an error, of the right size when small.
    tilt = Pose.from_axis_angle(np.array([0.0, 0.1, 0.0])).rotation
    assert rotation_error(truth @ tilt, truth, name) == pytest.approx(0.1, abs=1e-6)


def test_square_prism_keeps_its_axis():
    # A quarter turn about y moves the prism's x axis: not a symmetry of square-prism-x.
    quarter_y = Pose.from_axis_angle(np.array([0.0, np.pi / 2, 0.0])).rotation
    assert np.degrees(rotation_error(quarter_y, np.eye(3), "square-prism-x")) == pytest.approx(90.0, abs=1e-6)
    quarter_x = Pose.from_axis_angle(np.array([np.pi / 2, 0.0, 0.0])).rotation
    assert rotation_error(quarter_x, np.eye(3), "square-prism-x") < 1e-9


def test_quarter_turns_keep_head_and_tail_apart():
    # A peg whose ends differ: turning it end for end is an error, a quarter turn about x is not.
    end_for_end = Pose.from_axis_angle(np.array([0.0, np.pi, 0.0])).rotation
    assert np.degrees(rotation_error(end_for_end, np.eye(3), "quarter-turns-x")) == pytest.approx(180.0, abs=1e-6)
    assert rotation_error(end_for_end, np.eye(3), "square-prism-x") < 1e-9
    quarter_x = Pose.from_axis_angle(np.array([np.pi / 2, 0.0, 0.0])).rotation
    assert rotation_error(quarter_x, np.eye(3), "quarter-turns-x") < 1e-9


@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_continuous_symmetries(axis):
    rng = np.random.default_rng(1)
    a = np.eye(3)["xyz".index(axis)]
    truth = random_rotation(rng)
    spin = Pose.from_axis_angle(a * rng.uniform(-np.pi, np.pi)).rotation
    perpendicular = np.eye(3)[("xyz".index(axis) + 1) % 3]
    flip = Pose.from_axis_angle(perpendicular * np.pi).rotation
    assert rotation_error(truth @ spin, truth, f"axial-{axis}") < 1e-6
    assert rotation_error(truth @ spin @ flip, truth, f"cylinder-{axis}") < 1e-6
    # Without the flip symmetry, turning the axis over is a 180 degree error.
    assert np.degrees(rotation_error(truth @ spin @ flip, truth, f"axial-{axis}")) == pytest.approx(180.0, abs=1e-4)
    tilt = Pose.from_axis_angle(perpendicular * 0.2).rotation
    assert rotation_error(truth @ tilt @ spin, truth, f"cylinder-{axis}") == pytest.approx(0.2, abs=1e-6)
    assert rotation_error(random_rotation(rng), truth, "sphere") == 0.0


def test_batched_errors_and_pose_error():
    rng = np.random.default_rng(2)
    truths = np.stack([random_rotation(rng) for _ in range(5)])
    cube = SYMMETRIES["cube"].rotations
    estimates = truths @ cube[rng.integers(24, size=5)]
    assert np.all(rotation_error(estimates, truths, "cube") < 1e-6)
    assert np.all(rotation_error(estimates, truths, "none") > 0.5)  # different group elements
    est = Pose.from_rt(estimates, np.zeros((5, 3)) + [0.003, 0.0, 0.004])
    trans, rot = pose_error(est, Pose.from_rt(truths, np.zeros((5, 3))), "cube")
    assert np.allclose(trans, 0.005) and np.all(rot < 1e-6)


@pytest.mark.parametrize("name", ["cube", "square-prism-z", "cylinder-z", "axial-x", "sphere"])
def test_equivalent_nearest_looks_the_same_and_is_nearest(name):
    rng = np.random.default_rng(3)
    reference = random_rotation(rng)
    estimate = random_rotation(rng)
    chosen = equivalent_nearest(estimate, reference, name)
    # Same look: the chosen rotation is the estimate times a group element.
    assert rotation_error(chosen, estimate, name) < 1e-6
    # Nearest: its plain distance to the reference is the folded error.
    plain = np.arccos(np.clip((np.trace(reference.T @ chosen) - 1) / 2, -1, 1))
    assert plain == pytest.approx(float(rotation_error(estimate, reference, name)), abs=1e-5)


def test_unknown_symmetry_is_a_one_line_error():
    with pytest.raises(FociError, match="unknown symmetry 'cubic'.*accepted: .*cylinder-z"):
        get_symmetry("cubic")
    assert "cube" in SYMMETRY_NAMES and get_symmetry(None).is_trivial


# ----------------------------------------------------------------------------- gt and noisy


def test_gt_reads_privileged_poses_and_names_missing_objects():
    registry = get_registry()
    gt = registry.build("pose_estimator", "gt")
    with pytest.raises(PrivilegedAccessError, match="'gt-pose' was not granted"):
        gt.estimate(observation_with({"cube": Pose()}), "cube")  # not built by the pipeline: refused
    grant_part(gt)  # as the pipeline grants the recipe's parts what they declare
    pose = Pose.from_axis_angle(np.array([0.0, 0.0, 0.3]), [0.1, 0.0, 0.02])
    est = gt.estimate(observation_with({"cube": pose}), "cube")
    assert est.pose.allclose(pose) and est.confidence == 1.0
    assert gt.estimate(observation_with({}), GRIPPER).pose.allclose(Pose.from_rt(None, [0.1, 0.2, 0.3]))
    with pytest.raises(FociError, match="no pose of 'peg'; objects: cube"):
        gt.estimate(observation_with({"cube": pose}), "peg")


@pytest.mark.parametrize(
    "alias,bound_m,bound_deg", [("noisy-mild", 0.005, 2.0), ("noisy-medium", 0.01, 5.0), ("noisy-hard", 0.02, 10.0)]
)
def test_noise_stays_in_its_bounds_and_fills_them(alias, bound_m, bound_deg):
    noisy = get_registry().build("pose_estimator", alias, {"seed": 4})
    grant_part(noisy)  # its base is `gt`: granted as the pipeline grants the recipe's parts
    truth = Pose.from_rt(random_rotation(np.random.default_rng(5)), [0.1, -0.2, 0.05])
    obs = observation_with({"peg": truth})
    offsets, angles = [], []
    for _ in range(400):
        est = noisy.estimate(obs, "peg")
        offsets.append(est.pose.translation - truth.translation)
        angles.append(Rotation.from_matrix(est.pose.rotation @ truth.rotation.T).as_euler("xyz"))
    offsets, angles = np.abs(offsets), np.degrees(np.abs(angles))
    assert offsets.max() <= bound_m + 1e-12 and angles.max() <= bound_deg + 1e-9
    # Uniform over the whole box: the extremes come close to the bounds on every axis.
    assert np.all(offsets.max(axis=0) > 0.95 * bound_m) and np.all(angles.max(axis=0) > 0.95 * bound_deg)
    assert np.all(offsets.mean(axis=0) == pytest.approx(bound_m / 2, rel=0.15))


def test_noise_is_reproducible_by_seed_and_independent_of_object_order():
    registry = get_registry()
    poses = {"a": Pose.from_rt(None, [0.0, 0.0, 0.0]), "b": Pose.from_rt(None, [0.2, 0.0, 0.0])}
    obs = observation_with(poses)

    def draws(seed, order):
        est = registry.build("pose_estimator", "noisy", {"seed": seed, "base": "gt"})
        grant_part(est)
        out = {n: [] for n in poses}
        for _ in range(3):
            for n in order:
                out[n].append(est.estimate(obs, n).pose.matrix)
        return {n: np.stack(v) for n, v in out.items()}

    first, again, swapped, other = draws(7, "ab"), draws(7, "ab"), draws(7, "ba"), draws(8, "ab")
    for n in poses:
        assert np.array_equal(first[n], again[n]) and np.array_equal(first[n], swapped[n])
        assert not np.allclose(first[n], other[n])
        assert not np.allclose(first[n][0], first[n][1])  # independent per estimate
    assert not np.allclose(first["a"][:, :3, :3], first["b"][:, :3, :3])  # streams differ per object


def test_noisy_rejects_unknown_base_and_keys():
    registry = get_registry()
    with pytest.raises(FociError, match="unknown pose_estimator 'foundationpose'"):
        registry.build("pose_estimator", "noisy", {"base": "foundationpose"})
    with pytest.raises(Exception, match="rotaton_deg"):
        registry.build("pose_estimator", "noisy", {"rotaton_deg": 3})


# ----------------------------------------------------------------------------- registration


@pytest.fixture(scope="module")
def registration():
    return get_registry().build("pose_estimator", "registration")


@pytest.mark.parametrize("shape_name", ["cube", "peg", "l-tool", "charger", "holed-box"])
def test_registration_recovers_poses_from_partial_views(registration, shape_name):
    obj = shape(shape_name)
    rng = np.random.default_rng(10)
    trans_err, rot_err = [], []
    for _ in range(3):
        truth = random_resting_pose(obj, rng)
        obs = synthetic_observation({shape_name: (obj.mesh, truth)}, CAMERA, 0.001, rng)
        est = registration.estimate(obs, shape_name, obj.mesh)
        t, r = pose_error(est.pose, truth, obj.symmetry)
        trans_err.append(t)
        rot_err.append(np.degrees(r))
        assert 0.0 <= est.confidence <= 1.0
    if shape_name == "holed-box":
        # Seen from outside it is a cube but for the hole; when the hole is hidden the estimate may
        # be a cube rotation away, so only the best of three is held to the tolerance here.
        assert min(trans_err) < 0.005 and min(rot_err) < 3.0
    else:
        assert max(trans_err) < 0.005 and max(rot_err) < 3.0


def test_a_post_seen_end_on_is_stood_up_not_turned_over():
    """A square post with its frame at its foot looks the same turned over about its centre; the
    fit that turns it over puts the frame 6 cm up, on its top (crank-turn's knob). Its upright
    turns stand it up; without them one view in eight here comes out turned over."""
    post = boxes(([0, 0, 0.03], [0.011, 0.011, 0.03]))

    def errors(upright_turns: bool) -> list[tuple[float, float]]:
        estimator = get_registry().build("pose_estimator", "registration", {"upright_turns": upright_turns})
        rng, out = np.random.default_rng(0), []
        for _ in range(8):
            yaw, xy = rng.uniform(-np.pi, np.pi), rng.uniform(-0.1, 0.1, 2)
            truth = Pose.from_rt(axis_angle_to_matrix(np.array([0, 0, yaw])), [*xy, 0.02])
            obs = synthetic_observation({"post": (post, truth)}, CAMERA, 0.001, rng)
            t, r = pose_error(estimator.estimate(obs, "post", post).pose, truth, "quarter-turns-z")
            out.append((float(t), float(np.degrees(r))))
        return out

    assert all(t < 0.005 and r < 5 for t, r in errors(True))
    assert any(t > 0.05 for t, _ in errors(False))  # the views hold the case the turns are for


def test_registration_handles_arbitrary_orientations_and_occlusion(registration):
    rng = np.random.default_rng(11)
    tool, cube = shape("l-tool"), shape("cube")
    tool_pose = random_resting_pose(tool, rng, yaw_only=False)
    # The cube stands between the camera and the tool's handle, hiding part of it.
    cube_pose = Pose.from_rt(None, tool_pose.translation + [0.12, 0.0, 0.0])
    cube_pose = Pose.from_rt(None, [cube_pose.translation[0], cube_pose.translation[1], 0.02])
    obs = synthetic_observation({"tool": (tool.mesh, tool_pose), "cube": (cube.mesh, cube_pose)}, CAMERA, 0.001, rng)
    est = registration.estimate(obs, "tool", tool.mesh)
    t, r = pose_error(est.pose, tool_pose, "none")
    assert t < 0.005 and np.degrees(r) < 3.0 and est.confidence > 0.5


def test_registration_is_deterministic_and_reports_missing_views(registration):
    obj = shape("charger")
    rng = np.random.default_rng(12)
    obs = synthetic_observation({"charger": (obj.mesh, random_resting_pose(obj, rng))}, CAMERA, 0.001, rng)
    first = registration.estimate(obs, "charger", obj.mesh)
    fresh = get_registry().build("pose_estimator", "registration")
    assert fresh.estimate(obs, "charger", obj.mesh).pose.allclose(first.pose, atol=1e-12)
    few = observation_with({}, {"charger": obs.clouds["charger"][:4]})
    assert registration.estimate(few, "charger", obj.mesh).confidence == 0.0
    assert "failure" in registration.estimate(few, "charger", obj.mesh).info
    with pytest.raises(FociError, match="needs the mesh of 'charger'"):
        registration.estimate(obs, "charger")
    with pytest.raises(FociError, match="no cloud of 'plug'; clouds: charger"):
        registration.estimate(obs, "plug", obj.mesh)


def test_registration_point_to_plane_refinement_and_fgr(registration):
    gicp = get_registry().build(
        "pose_estimator", "registration", {"refinement": "point-to-plane", "global_method": "fgr"}
    )
    obj = shape("peg")
    rng = np.random.default_rng(13)
    truth = random_resting_pose(obj, rng)
    obs = synthetic_observation({"peg": (obj.mesh, truth)}, CAMERA, 0.001, rng)
    t, r = pose_error(gicp.estimate(obs, "peg", obj.mesh).pose, truth, obj.symmetry)
    assert t < 0.005 and np.degrees(r) < 3.0


# ----------------------------------------------------------------------------- canonicalisation


def test_canonical_clouds_do_not_depend_on_the_scene_pose():
    rng = np.random.default_rng(20)
    obj = shape("l-tool")
    pose_a = Pose.from_rt(random_rotation(rng), [0.1, 0.0, 0.1])
    pose_b = Pose.from_rt(random_rotation(rng), [-0.2, 0.3, 0.0])
    cloud_a = render = synthetic_observation({"t": (obj.mesh, pose_a)}, CAMERA, 0.0, rng).clouds["t"]
    assert len(render) > 50
    local = pose_a.inv().apply(cloud_a)
    cloud_b = pose_b.apply(local)
    a = canonicalize(cloud_a, pose_a, rng=np.random.default_rng(0))
    b = canonicalize(cloud_b, pose_b, rng=np.random.default_rng(0))
    assert a.shape == (2048, 3) and a.dtype == np.float32
    assert np.allclose(a, b, atol=1e-5)
    # In its own frame the cloud lies within the mesh's bounds.
    lo, hi = obj.mesh.vertices.min(axis=0), obj.mesh.vertices.max(axis=0)
    assert np.all(a >= lo - 1e-3) and np.all(a <= hi + 1e-3)


def test_voxelisation_and_sampling_methods():
    rng = np.random.default_rng(21)
    dense = rng.uniform(-0.05, 0.05, size=(20000, 3))
    fps = canonicalize(dense, Pose(), voxel_size=0.004, num_points=256, sampling="fps", rng=np.random.default_rng(1))
    rnd = canonicalize(dense, Pose(), voxel_size=0.004, num_points=256, sampling="random", rng=np.random.default_rng(1))

    def min_gap(p):
        d = np.linalg.norm(p[:, None] - p[None], axis=2)
        return d[~np.eye(len(p), dtype=bool)].min()

    assert len(np.unique(fps, axis=0)) == 256 and len(np.unique(rnd, axis=0)) == 256
    assert min_gap(fps) > 2 * min_gap(rnd)  # farthest-point sampling spreads the points out
    # Voxel means: at most one point per 4 mm cell, so a 1 cm patch gives only a few points.
    patch = rng.uniform(0.0, 0.01, size=(5000, 3))
    few = canonicalize(patch, Pose(), voxel_size=0.004, num_points=64, rng=np.random.default_rng(2))
    assert few.shape == (64, 3) and len(np.unique(few, axis=0)) <= 27
    again = canonicalize(patch, Pose(), voxel_size=0.004, num_points=64, rng=np.random.default_rng(2))
    assert np.array_equal(few, again)


def test_canonicalisation_errors_name_the_object():
    with pytest.raises(FociError, match="'peg': the cloud is empty"):
        canonicalize(np.zeros((0, 3)), Pose(), name="peg")
    with pytest.raises(FociError, match="unknown sampling 'poisson'; accepted: fps, random"):
        canonicalize(np.ones((5, 3)), Pose(), sampling="poisson")
    obs = observation_with({}, {"cube": np.ones((10, 3))})
    with pytest.raises(FociError, match="no cloud of 'peg'"):
        canonicalize_observation(obs, {"peg": Pose()})
    out = canonicalize_observation(obs, {"cube": Pose.from_rt(None, [1.0, 1.0, 1.0])}, num_points=8)
    assert np.allclose(out["cube"], 0.0)


# ----------------------------------------------------------------------------- tracking along a demo


def _pick_place_demo(rng: np.random.Generator, length: int = 40, close: int = 12, release: int = 30):
    """TCP moving along a curve; the cube sits still, is carried rigidly from `close` to `release`
    with a fixed grasp offset, then stays where it was released."""
    t = np.linspace(0, 1, length)
    rot = np.stack([Pose.from_axis_angle(np.array([0.0, 0.0, 1.5 * s])).rotation for s in t])
    tcp = Pose.from_rt(rot, np.stack([0.3 * t, 0.1 * np.sin(3 * t), 0.2 + 0.1 * t], axis=1))
    offset = Pose.from_axis_angle(np.array([np.pi, 0.0, 0.2]), [0.0, 0.0, 0.01])
    cube = np.empty((length, 4, 4))
    cube[:close] = (tcp[close] @ offset).matrix
    cube[close : release + 1] = (tcp[close : release + 1] @ offset).matrix
    cube[release + 1 :] = cube[release]
    task = TaskSpec(
        "pick-place",
        "test",
        "none",
        "",
        (
            SubtaskSpec(InteractionKind.GOI, GRIPPER, "cube", "pick", "close"),
            SubtaskSpec(InteractionKind.OOI, "cube", "bin", "place", "open"),
            SubtaskSpec(InteractionKind.GOI, GRIPPER, "bin", "retreat", "none"),
        ),
        ("cube", "bin"),
        symmetries={"cube": "cube"},
    )
    demo = Demo(
        "pick-place",
        0,
        tcp,
        np.arange(length) >= close,
        np.zeros((length, 7)),
        {"cube": Pose(cube), "bin": Pose.identity((length,))},
        [close, release, length - 1],
        {},
        True,
    )
    return task, demo, offset


def test_grasp_intervals_follow_gripper_events():
    task, demo, _ = _pick_place_demo(np.random.default_rng(0))
    assert grasp_intervals(task, demo) == {"cube": [(12, 30)]}
    bad = Demo(demo.task, 0, demo.tcp_poses, demo.gripper_closed, demo.qpos, demo.object_poses, [12], {}, True)
    with pytest.raises(FociError, match="1 subtask ends but task 'pick-place' has 3 subtasks"):
        grasp_intervals(task, bad)


def test_grasped_object_is_carried_with_the_gripper_and_noise_averages_out():
    rng = np.random.default_rng(30)
    task, demo, offset = _pick_place_demo(rng)
    truth = demo.object_poses["cube"]
    noisy = get_registry().build("pose_estimator", "noisy-mild", {"seed": 1})
    grant_part(noisy)
    cube_syms = SYMMETRIES["cube"].rotations
    estimates = {}
    for step in (0, 12, 16, 20, 24, 28, 35):
        noisy_pose = noisy.estimate(observation_with({"cube": truth[step]}), "cube").pose
        # A symmetric cube: the estimator may return any of its 24 equivalent frames.
        flipped = Pose.from_rt(noisy_pose.rotation @ cube_syms[rng.integers(24)], noisy_pose.translation)
        estimates[step] = PoseEstimate(flipped, 0.9)
    track = track_object(
        "cube", demo.length, estimates, demo.tcp_poses, grasp_intervals(task, demo)["cube"], symmetry="cube"
    )
    assert list(track.origin[[0, 5, 12, 20, 30, 31, 35, 39]]) == [
        OBSERVED,
        AT_REST,
        CARRIED,
        CARRIED,
        CARRIED,
        AT_REST,
        OBSERVED,
        AT_REST,
    ]
    # Carried: exactly the TCP composed with one offset, so the relative pose never jitters.
    rel = track.poses[12:31].inv() @ demo.tcp_poses[12:31]
    assert np.allclose(rel.matrix, rel[0].matrix, atol=1e-9)
    # One consistent frame for the cube (no jumps between its 24 equivalent frames).
    steps = np.arange(demo.length - 1)
    jumps = np.degrees(Pose(track.poses.matrix[steps]).distance(Pose(track.poses.matrix[steps + 1]))[1])
    assert jumps.max() < 15.0
    # Averaging five grasp-time estimates beats the mild noise bound on the carried poses.
    t_err, r_err = pose_error(track.poses[12:31], truth[12:31], "cube")
    assert t_err.max() < 0.005 and np.degrees(r_err).max() < 2.0
    assert len(track.grasp_offset) == 1


def test_unobserved_grasp_uses_the_pose_before_it():
    task, demo, offset = _pick_place_demo(np.random.default_rng(31))
    truth = demo.object_poses["cube"]
    track = track_object(
        "cube",
        demo.length,
        {3: PoseEstimate(truth[3], 1.0), 20: PoseEstimate(truth[20], 0.1)},
        demo.tcp_poses,
        [(12, 30)],
    )
    assert np.allclose(track.poses.matrix, truth.matrix, atol=1e-9)  # the low-confidence one is ignored
    assert track.grasp_offset[0].allclose(offset, atol=1e-9)
    with pytest.raises(FociError, match="no pose estimate of 'cube' with confidence >= 0.3"):
        track_object("cube", demo.length, {3: PoseEstimate(truth[3], 0.1)}, demo.tcp_poses, [(12, 30)])


def test_an_object_no_subtask_moves_keeps_one_pose_through_a_bad_view():
    """A cabinet seen half hidden by the hand comes back turned by a quarter: one pose for the
    whole demo from the estimates that agree with the most confident, the outlier left out."""
    rng = np.random.default_rng(33)
    truth = Pose.from_rt(random_rotation(rng), [0.3, -0.1, 0.2])
    quarter = Pose.from_rt(np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]), np.array([0.01, 0.0, 0.0]))
    estimates = {
        0: PoseEstimate(truth, 0.9),
        47: PoseEstimate(truth @ quarter, 0.6),
        119: PoseEstimate(Pose.from_rt(truth.rotation, truth.translation + [0.002, 0, 0]), 0.9),
    }
    track = still_track("cabinet", 120, estimates)
    assert np.allclose(track.poses.matrix, track.poses[0].matrix)
    assert np.linalg.norm(track.poses[60].translation - truth.translation) < 0.0015
    assert np.degrees(truth.distance(track.poses[60])[1]) < 0.5
    assert list(track.origin[[0, 47, 60, 119]]) == [OBSERVED, AT_REST, AT_REST, OBSERVED]
    with pytest.raises(FociError, match="no pose estimate of 'cabinet'"):
        still_track("cabinet", 120, {0: PoseEstimate(truth, 0.1)})


def test_an_in_grasp_view_far_from_the_pose_before_the_grasp_is_left_out():
    task, demo, offset = _pick_place_demo(np.random.default_rng(34))
    truth = demo.object_poses["cube"]
    wrong = Pose.from_rt(truth[20].rotation, truth[20].translation + [0.1, 0, 0])  # the hand over it
    track = track_object(
        "cube", demo.length, {3: PoseEstimate(truth[3], 1.0), 20: PoseEstimate(wrong, 0.9)}, demo.tcp_poses, [(12, 30)]
    )
    assert track.grasp_offset[0].allclose(offset, atol=1e-9)
    assert np.allclose(track.poses.matrix[12:31], truth.matrix[12:31], atol=1e-9)


def test_mean_pose_of_close_poses():
    rng = np.random.default_rng(32)
    centre = Pose.from_rt(random_rotation(rng), [0.1, 0.2, 0.3])
    poses = [centre @ Pose.from_axis_angle(s * np.array([0.0, 0.0, 0.05]), [s * 0.01, 0.0, 0.0]) for s in (-1, 1)]
    assert mean_pose(poses).allclose(centre, atol=1e-9)


# ----------------------------------------------------------------------------- registration internals


@pytest.mark.parametrize("shape_name", ["cube", "peg", "l-tool", "charger", "holed-box"])
def test_detected_symmetry_matches_the_shape(shape_name):
    from foci_perception.symmetry_detect import detect_symmetry

    obj = shape(shape_name)
    assert detect_symmetry(obj.mesh) == obj.symmetry


def test_internal_faces_of_overlapping_parts_are_dropped():
    from foci_core.perception.pointcloud import sample_surface
    from foci_perception.registration.model import outer_surface
    from foci_perception.synthetic import _box, merge_meshes

    # Two boxes overlapping by half: the faces inside the union must go, the outside stays.
    mesh = merge_meshes([_box((0.02, 0.02, 0.02), (0.0, 0.0, 0.0)), _box((0.02, 0.02, 0.02), (0.02, 0.0, 0.0))])
    points, normals = sample_surface(mesh, 4000, np.random.default_rng(0))
    kept, _ = outer_surface(mesh, points, normals, 0.08)
    inside = (kept[:, 0] > -0.0199) & (kept[:, 0] < 0.0399) & np.all(np.abs(kept[:, 1:]) < 0.0199, axis=1)
    assert not inside.any()
    # 10 of the 12 faces are outside (the coplanar side faces of both boxes count twice).
    assert len(kept) / len(points) == pytest.approx(10 / 12, abs=0.03)


def test_batched_point_to_plane_converges_from_rough_starts():
    from foci_core.perception.pointcloud import sample_surface
    from foci_perception.registration.icp import NearestGrid, batched_point_to_plane
    from foci_perception.registration.levels import build_level

    obj = shape("l-tool")
    points, normals = sample_surface(obj.mesh, 6000, np.random.default_rng(1))
    model = build_level(points, 0.006, normals)
    grid = NearestGrid(model.points, 0.05, 0.003)
    rng = np.random.default_rng(2)
    observed = points[rng.choice(len(points), 300, replace=False)]
    starts = np.stack(
        [Pose.from_axis_angle(rng.uniform(-0.25, 0.25, 3), rng.uniform(-0.01, 0.01, 3)).matrix for _ in range(6)]
    )

    def exact(moved):
        _, index = model.tree.query(moved.reshape(-1, 3))
        return index.reshape(moved.shape[:-1]), np.ones(moved.shape[:-1], dtype=bool)

    t, r = Pose(batched_point_to_plane(observed, model, exact, starts, 0.05, 30)).distance(Pose.identity((6,)))
    assert np.all(t < 0.0005) and np.all(np.degrees(r) < 0.3)
    # The grid look-up (coarse stage) is off by up to a cell: close, not exact.
    t, r = Pose(batched_point_to_plane(observed, model, grid.query, starts, 0.05, 30)).distance(Pose.identity((6,)))
    assert np.all(t < 0.003) and np.all(np.degrees(r) < 2.0)


def test_view_hides_what_is_outside_the_image_or_behind_another_object():
    from foci_perception.registration.visibility import View

    camera = look_at_camera([0.5, 0.0, 0.0], [0.0, 0.0, 0.0], 64, 64, np.radians(40))
    occluder = np.array([[0.25, 0.0, 0.0]])  # on the optical axis, halfway
    view = View(camera.extrinsics.translation, camera, occluder)
    seen = view.can_see(np.array([[0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 0.01]]))
    assert list(seen) == [False, True, False, True]


def test_kabsch_and_rotation_spread():
    from foci_perception.registration.hypotheses import super_fibonacci_rotations
    from foci_perception.registration.icp import kabsch

    rng = np.random.default_rng(40)
    truth = np.stack([Pose.from_rt(random_rotation(rng), rng.normal(size=3)).matrix for _ in range(4)])
    src = rng.normal(size=(4, 5, 3))
    dst = src @ np.swapaxes(truth[:, :3, :3], 1, 2) + truth[:, None, :3, 3]
    assert np.allclose(kabsch(src, dst), truth, atol=1e-9)
    grid = super_fibonacci_rotations(48)
    assert np.allclose(np.linalg.det(grid), 1.0)
    # Every rotation lies within about 61 degrees of one of the 48 (measured over 2000 probes).
    probes = np.stack([random_rotation(rng) for _ in range(200)])
    nearest = rotation_error(probes[:, None], grid[None], "none").min(axis=1)
    assert np.degrees(nearest.max()) < 65.0


def test_the_arm_hides_surface_without_costing_the_pose_and_lowers_the_confidence(registration):
    """Surface behind the robot's links is not expected (the pose stays right), and the confidence
    falls with the share of the object the arm hides: a hand-covered sliver that fits well must
    not outrank a clear view when a demo's poses are tracked."""
    import dataclasses

    from foci_perception.synthetic import _box

    obj = shape("holed-box")
    truth = Pose.from_rt(None, [-0.05, 0.0, obj.rest_height])
    # A plate between the camera and the box, as a hand over it would be: it hides about half.
    plate = Pose.from_rt(None, [0.13, 0.0, 0.22])
    rng = np.random.default_rng(13)
    both = synthetic_observation(
        {"box": (obj.mesh, truth), "hand": (_box((0.01, 0.07, 0.05)), plate)}, CAMERA, 0.001, rng
    )
    hidden = dataclasses.replace(both, clouds={"box": both.clouds["box"]}, robot_cloud=both.clouds["hand"])
    clear = synthetic_observation({"box": (obj.mesh, truth)}, CAMERA, 0.001, rng)

    seen_clear = registration.estimate(clear, "box", obj.mesh)
    seen_hidden = registration.estimate(hidden, "box", obj.mesh)
    t, r = pose_error(seen_hidden.pose, truth, obj.symmetry)
    assert t < 0.005 and np.degrees(r) < 3.0
    assert 0.2 < seen_hidden.info["unhidden"] < 0.8 and seen_clear.info["unhidden"] == 1.0
    assert seen_hidden.confidence < 0.85 * seen_clear.confidence
    blind = get_registry().build("pose_estimator", "registration", {"robot_occludes": False})
    assert blind.estimate(hidden, "box", obj.mesh).info["unhidden"] == 1.0
