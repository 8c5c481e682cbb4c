import numpy as np
import pytest

from foci_core.geometry.se3 import (
    Pose,
    matrix_to_quat,
    matrix_to_rot6d,
    quat_to_matrix,
    resample_poses,
    rot6d_to_matrix,
    rotation_angle,
    slerp_quat,
)


def random_poses(n, seed=0):
    rng = np.random.default_rng(seed)
    return Pose.from_axis_angle(rng.normal(size=(n, 3)), rng.normal(size=(n, 3)))


def test_compose_and_inverse():
    a, b = random_poses(5, 1), random_poses(5, 2)
    assert (a @ a.inv()).allclose(Pose.identity((5,)), atol=1e-10)
    pts = np.random.default_rng(3).normal(size=(5, 7, 3))
    np.testing.assert_allclose((a @ b).apply(pts), a.apply(b.apply(pts)), atol=1e-10)


@pytest.mark.parametrize("order", ["wxyz", "xyzw"])
def test_quaternion_round_trip_and_order(order):
    p = random_poses(20, 4)
    q = p.quat(order)
    back = Pose.from_pos_quat(p.translation, q, order)
    assert back.allclose(p, atol=1e-9)
    # a 90 degree turn about z: w = cos(45 deg) sits first or last according to the order
    rz = quat_to_matrix(np.array([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]), "wxyz")
    np.testing.assert_allclose(rz @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    xyzw = matrix_to_quat(rz, "xyzw")
    np.testing.assert_allclose(xyzw, [0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4)], atol=1e-12)


def test_bad_quaternion_order_is_rejected():
    with pytest.raises(ValueError, match="wxyz"):
        quat_to_matrix(np.array([1.0, 0, 0, 0]), "wxzy")


def test_rot6d_round_trip_and_gram_schmidt():
    r = random_poses(10, 5).rotation
    np.testing.assert_allclose(rot6d_to_matrix(matrix_to_rot6d(r)), r, atol=1e-10)
    noisy = matrix_to_rot6d(r) + np.random.default_rng(6).normal(scale=0.05, size=(10, 6))
    m = rot6d_to_matrix(noisy)
    np.testing.assert_allclose(m @ np.swapaxes(m, -1, -2), np.broadcast_to(np.eye(3), (10, 3, 3)), atol=1e-10)
    np.testing.assert_allclose(np.linalg.det(m), 1.0, atol=1e-10)


def test_vector9_round_trip():
    p = random_poses(4, 7)
    assert Pose.from_vector9(p.vector9()).allclose(p, atol=1e-10)


def test_slerp_takes_the_short_way_and_handles_double_cover():
    q0 = np.array([1.0, 0, 0, 0])
    q1 = -quat_to_matrix_q(np.pi / 2)  # the same rotation as +q1, other sheet of the cover
    mid = slerp_quat(q0, q1, 0.5)
    angle = rotation_angle(quat_to_matrix(mid, "wxyz"))
    assert abs(angle - np.pi / 4) < 1e-9


def quat_to_matrix_q(angle):
    return np.array([np.cos(angle / 2), 0, 0, np.sin(angle / 2)])


def test_interpolate_endpoints_and_midpoint():
    a = Pose.from_axis_angle(np.array([0, 0, 0.0]), np.array([0, 0, 0.0]))
    b = Pose.from_axis_angle(np.array([0, 0, 1.0]), np.array([1.0, 2.0, 0]))
    assert a.interpolate(b, 0.0).allclose(a) and a.interpolate(b, 1.0).allclose(b, atol=1e-12)
    m = a.interpolate(b, 0.5)
    np.testing.assert_allclose(m.translation, [0.5, 1.0, 0])
    assert abs(rotation_angle(m.rotation) - 0.5) < 1e-9


def test_resample_poses_spans_the_interval():
    traj = Pose.from_rt(None, np.stack([np.arange(11.0), np.zeros(11), np.zeros(11)], -1))
    r = resample_poses(traj, 5, 2, 6)
    np.testing.assert_allclose(r.translation[:, 0], [2, 3, 4, 5, 6])
    r = resample_poses(traj, 3, 0.5, 1.5)
    np.testing.assert_allclose(r.translation[:, 0], [0.5, 1.0, 1.5])


def test_distance():
    a = Pose()
    b = Pose.from_axis_angle(np.array([0.3, 0, 0]), np.array([0, 0.04, 0]))
    t, r = a.distance(b)
    assert abs(t - 0.04) < 1e-12 and abs(r - 0.3) < 1e-9


def test_torch_6d_matches_numpy():
    torch = pytest.importorskip("torch")
    from foci_core.geometry import se3_torch

    p = random_poses(6, 8)
    v = torch.tensor(p.vector9())
    m = se3_torch.vector9_to_matrix(v).numpy()
    np.testing.assert_allclose(m, p.matrix, atol=1e-10)
    back = se3_torch.matrix_to_vector9(torch.tensor(p.matrix)).numpy()
    np.testing.assert_allclose(back, p.vector9(), atol=1e-10)
    ang = se3_torch.geodesic_angle(torch.tensor(p.rotation), torch.tensor(p.rotation)).numpy()
    assert np.all(ang < 1e-3)
