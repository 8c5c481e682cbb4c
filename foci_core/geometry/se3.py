"""Rigid transforms (SE(3)) and rotation conversions, batched over leading axes.

`Pose` wraps an array of homogeneous matrices with shape (..., 4, 4). Quaternion order is never
implicit: every function that takes or returns a quaternion has an `order` argument, "wxyz"
(SAPIEN / ManiSkill) or "xyzw" (SciPy / ROS). The 6D rotation is the first two *columns* of the
rotation matrix, concatenated (Zhou et al., 2019), and comes back to SO(3) by Gram-Schmidt.
Torch versions of the 6D conversions live in `foci_core.geometry.se3_torch` so that this module needs no
torch.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Literal

import numpy as np

QuatOrder = Literal["wxyz", "xyzw"]
_EPS = 1e-12


def _check_order(order: str) -> None:
    if order not in ("wxyz", "xyzw"):
        raise ValueError(f"quaternion order must be 'wxyz' or 'xyzw', got {order!r}")


# --------------------------------------------------------------------------- rotations


def quat_to_matrix(q: np.ndarray, order: QuatOrder) -> np.ndarray:
    """(..., 4) quaternion -> (..., 3, 3) rotation matrix. The quaternion is normalised first."""
    _check_order(order)
    q = np.asarray(q, dtype=np.float64)
    if order == "xyzw":
        q = q[..., [3, 0, 1, 2]]
    q = q / np.maximum(np.linalg.norm(q, axis=-1, keepdims=True), _EPS)
    w, x, y, z = np.moveaxis(q, -1, 0)
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0] = 1 - 2 * (y * y + z * z)
    m[..., 0, 1] = 2 * (x * y - z * w)
    m[..., 0, 2] = 2 * (x * z + y * w)
    m[..., 1, 0] = 2 * (x * y + z * w)
    m[..., 1, 1] = 1 - 2 * (x * x + z * z)
    m[..., 1, 2] = 2 * (y * z - x * w)
    m[..., 2, 0] = 2 * (x * z - y * w)
    m[..., 2, 1] = 2 * (y * z + x * w)
    m[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return m


def matrix_to_quat(m: np.ndarray, order: QuatOrder) -> np.ndarray:
    """(..., 3, 3) rotation -> (..., 4) unit quaternion with w >= 0 (one of the double cover)."""
    _check_order(order)
    m = np.asarray(m, dtype=np.float64)
    flat = m.reshape(-1, 3, 3)
    out = np.empty((flat.shape[0], 4))
    for i, r in enumerate(flat):
        tr = r[0, 0] + r[1, 1] + r[2, 2]
        if tr > 0:
            s = np.sqrt(tr + 1.0) * 2
            w, x, y, z = 0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s
        elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
            s = np.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2]) * 2
            w, x, y, z = (r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s
        elif r[1, 1] > r[2, 2]:
            s = np.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2]) * 2
            w, x, y, z = (r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s
        else:
            s = np.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1]) * 2
            w, x, y, z = (r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s
        q = np.array([w, x, y, z])
        q /= np.linalg.norm(q)
        out[i] = q if q[0] >= 0 else -q
    quats = out.reshape(m.shape[:-2] + (4,))
    return quats if order == "wxyz" else quats[..., [1, 2, 3, 0]]


def matrix_to_rot6d(m: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 6): first column then second column."""
    m = np.asarray(m, dtype=np.float64)
    return np.concatenate([m[..., :, 0], m[..., :, 1]], axis=-1)


def rot6d_to_matrix(r6: np.ndarray) -> np.ndarray:
    """(..., 6) -> (..., 3, 3) by Gram-Schmidt; any 6-vector with independent halves is valid."""
    r6 = np.asarray(r6, dtype=np.float64)
    a, b = r6[..., :3], r6[..., 3:]
    x = a / np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), _EPS)
    b = b - np.sum(x * b, axis=-1, keepdims=True) * x
    y = b / np.maximum(np.linalg.norm(b, axis=-1, keepdims=True), _EPS)
    z = np.cross(x, y)
    return np.stack([x, y, z], axis=-1)


def axis_angle_to_matrix(rotvec: np.ndarray) -> np.ndarray:
    """(..., 3) rotation vector (axis * angle, radians) -> (..., 3, 3), by Rodrigues."""
    v = np.asarray(rotvec, dtype=np.float64)
    theta = np.linalg.norm(v, axis=-1, keepdims=True)
    k = v / np.maximum(theta, _EPS)
    kx, ky, kz = np.moveaxis(k, -1, 0)
    zero = np.zeros_like(kx)
    K = np.stack([zero, -kz, ky, kz, zero, -kx, -ky, kx, zero], axis=-1).reshape(v.shape[:-1] + (3, 3))
    th = theta[..., None]
    eye = np.broadcast_to(np.eye(3), K.shape)
    return eye + np.sin(th) * K + (1 - np.cos(th)) * (K @ K)


def matrix_to_axis_angle(m: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 3) rotation vector with angle in [0, pi]."""
    q = matrix_to_quat(m, "wxyz")
    w = np.clip(q[..., 0], -1.0, 1.0)
    angle = 2 * np.arccos(w)
    s = np.sqrt(np.maximum(1 - w * w, 0.0))
    axis = np.where(s[..., None] > 1e-9, q[..., 1:] / np.maximum(s[..., None], _EPS), 0.0)
    return axis * angle[..., None]


def rotation_angle(m: np.ndarray) -> np.ndarray:
    """Geodesic angle (radians) of (..., 3, 3) rotations."""
    m = np.asarray(m, dtype=np.float64)
    cos = (np.trace(m, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.arccos(np.clip(cos, -1.0, 1.0))


def slerp_quat(q0: np.ndarray, q1: np.ndarray, t: np.ndarray | float) -> np.ndarray:
    """Spherical interpolation of wxyz (or xyzw: order does not matter here) unit quaternions.

    Takes the short way round: q1 is flipped when the dot product is negative (double cover).
    """
    q0 = np.asarray(q0, dtype=np.float64)
    q1 = np.asarray(q1, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin = np.sin(theta)
    near = sin < 1e-6
    w0 = np.where(near, 1 - t, np.sin((1 - t) * theta) / np.where(near, 1.0, sin))
    w1 = np.where(near, t, np.sin(t * theta) / np.where(near, 1.0, sin))
    q = w0 * q0 + w1 * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


# --------------------------------------------------------------------------- Pose


class Pose:
    """A batch of rigid transforms, stored as (..., 4, 4) float64 homogeneous matrices.

    `a @ b` composes (apply b, then a: x_world = a @ b @ x); `a.inv()` inverts; indexing and
    `len()` act on the batch axes. A single pose has batch shape ().
    """

    __slots__ = ("matrix",)
    __array_priority__ = 1000  # make `ndarray @ Pose` defer to Pose.__rmatmul__

    def __init__(self, matrix: np.ndarray | None = None):
        if matrix is None:
            matrix = np.eye(4)
        m = np.array(matrix, dtype=np.float64)
        if m.shape[-2:] != (4, 4):
            raise ValueError(f"a Pose needs (..., 4, 4) matrices, got shape {m.shape}")
        self.matrix = m

    # constructors --------------------------------------------------------------
    @classmethod
    def identity(cls, shape: Sequence[int] = ()) -> Pose:
        return cls(np.broadcast_to(np.eye(4), tuple(shape) + (4, 4)).copy())

    @classmethod
    def from_rt(cls, rotation: np.ndarray | None = None, translation: np.ndarray | None = None) -> Pose:
        if rotation is None and translation is None:
            return cls()
        if rotation is None:
            translation = np.asarray(translation, dtype=np.float64)
            rotation = np.broadcast_to(np.eye(3), translation.shape[:-1] + (3, 3))
        rotation = np.asarray(rotation, dtype=np.float64)
        if translation is None:
            translation = np.zeros(rotation.shape[:-2] + (3,))
        translation = np.asarray(translation, dtype=np.float64)
        shape = np.broadcast_shapes(rotation.shape[:-2], translation.shape[:-1])
        m = np.zeros(shape + (4, 4))
        m[..., :3, :3] = rotation
        m[..., :3, 3] = translation
        m[..., 3, 3] = 1.0
        return cls(m)

    @classmethod
    def from_pos_quat(cls, position: np.ndarray, quat: np.ndarray, order: QuatOrder) -> Pose:
        return cls.from_rt(quat_to_matrix(quat, order), position)

    @classmethod
    def from_pos_rot6d(cls, position: np.ndarray, rot6d: np.ndarray) -> Pose:
        return cls.from_rt(rot6d_to_matrix(rot6d), position)

    @classmethod
    def from_vector9(cls, vec: np.ndarray) -> Pose:
        """(..., 9) = xyz + 6D rotation, the model's pose encoding."""
        vec = np.asarray(vec, dtype=np.float64)
        return cls.from_pos_rot6d(vec[..., :3], vec[..., 3:9])

    @classmethod
    def from_axis_angle(cls, rotvec: np.ndarray, translation: np.ndarray | None = None) -> Pose:
        return cls.from_rt(axis_angle_to_matrix(rotvec), translation)

    @classmethod
    def stack(cls, poses: Iterable[Pose]) -> Pose:
        return cls(np.stack([p.matrix for p in poses]))

    # views ---------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, ...]:
        return self.matrix.shape[:-2]

    @property
    def rotation(self) -> np.ndarray:
        return self.matrix[..., :3, :3]

    @property
    def translation(self) -> np.ndarray:
        return self.matrix[..., :3, 3]

    def quat(self, order: QuatOrder) -> np.ndarray:
        return matrix_to_quat(self.rotation, order)

    def pos_quat(self, order: QuatOrder) -> np.ndarray:
        """(..., 7): position then quaternion in the given order."""
        return np.concatenate([self.translation, self.quat(order)], axis=-1)

    def rot6d(self) -> np.ndarray:
        return matrix_to_rot6d(self.rotation)

    def vector9(self) -> np.ndarray:
        return np.concatenate([self.translation, self.rot6d()], axis=-1)

    def axis_angle(self) -> np.ndarray:
        return matrix_to_axis_angle(self.rotation)

    # algebra -------------------------------------------------------------------
    def inv(self) -> Pose:
        r = self.rotation
        rt = np.swapaxes(r, -1, -2)
        t = -np.einsum("...ij,...j->...i", rt, self.translation)
        return Pose.from_rt(rt, t)

    def __matmul__(self, other):
        if isinstance(other, Pose):
            return Pose(self.matrix @ other.matrix)
        return NotImplemented

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Transform (..., N, 3) points (broadcast over the batch)."""
        p = np.asarray(points, dtype=np.float64)
        return np.einsum("...ij,...nj->...ni", self.rotation, p) + self.translation[..., None, :]

    def interpolate(self, other: Pose, t: np.ndarray | float) -> Pose:
        """Geodesic-per-part interpolation: linear in translation, slerp in rotation (t in [0, 1])."""
        t_arr = np.asarray(t, dtype=np.float64)
        q = slerp_quat(self.quat("wxyz"), other.quat("wxyz"), t_arr)
        p = (1 - t_arr)[..., None] * self.translation + t_arr[..., None] * other.translation
        return Pose.from_pos_quat(p, q, "wxyz")

    def distance(self, other: Pose) -> tuple[np.ndarray, np.ndarray]:
        """(translation distance in metres, rotation angle in radians) between poses."""
        d = self.inv() @ other
        return np.linalg.norm(d.translation, axis=-1), rotation_angle(d.rotation)

    # container -----------------------------------------------------------------
    def __len__(self) -> int:
        if not self.shape:
            raise TypeError("a single Pose has no length")
        return self.shape[0]

    def __getitem__(self, idx) -> Pose:
        if not self.shape:
            raise TypeError("a single Pose cannot be indexed")
        return Pose(self.matrix[idx])

    def __iter__(self):
        for i in range(len(self)):
            yield self[i]

    def copy(self) -> Pose:
        return Pose(self.matrix.copy())

    def allclose(self, other: Pose, atol: float = 1e-8) -> bool:
        return bool(np.allclose(self.matrix, other.matrix, atol=atol))

    def __repr__(self) -> str:
        if not self.shape:
            x, y, z = self.translation
            qw, qx, qy, qz = self.quat("wxyz")
            return f"Pose(xyz=[{x:.4f}, {y:.4f}, {z:.4f}], wxyz=[{qw:.4f}, {qx:.4f}, {qy:.4f}, {qz:.4f}])"
        return f"Pose(batch={self.shape})"


def resample_poses(poses: Pose, n: int, start: float | None = None, end: float | None = None) -> Pose:
    """n poses uniformly spaced in time over the index range [start, end] of a pose sequence.

    Fractional indices are filled by SE(3) interpolation between the neighbouring frames.
    """
    if len(poses.shape) != 1:
        raise ValueError("resample_poses needs a 1-D sequence of poses")
    last = len(poses) - 1
    start = 0.0 if start is None else float(start)
    end = float(last) if end is None else float(end)
    times = np.linspace(start, end, n) if n > 1 else np.array([end])
    lo = np.clip(np.floor(times).astype(int), 0, last)
    hi = np.clip(lo + 1, 0, last)
    frac = times - lo
    return poses[lo].interpolate(poses[hi], frac)
