"""Rotational symmetries of rigid objects, and rotation errors folded under them.

A symmetry is a group G of rotations, expressed in the object's own frame (origin at the centre of
symmetry), such that the object looks the same at pose T and at T @ g for every g in G. A pose
estimate that differs from the truth by such a g is therefore not an error. `TaskSpec.symmetries`
maps an object name to one of the names in `SYMMETRY_NAMES`:

- `none`: no symmetry;
- `cube`: the 24 rotations of a cube;
- `box`: a cuboid with three different side lengths (4 rotations: identity, 180 deg about x, y, z);
- `square-prism-x|y|z`: a cuboid whose cross-section normal to that axis is a square (8 rotations);
- `quarter-turns-x|y|z`: the 4 quarter turns about that axis only (a square prism whose two
  ends differ, e.g. by colour: ManiSkill's PegInsertionSide peg);
- `flip-x|y|z`: only a half turn about that axis (2 rotations);
- `axial-x|y|z`: any rotation about that axis (a cone, a cup without handle);
- `cylinder-x|y|z`: any rotation about that axis, and a half turn about a perpendicular one;
- `sphere`: every rotation.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from foci_core.errors import FociError
from foci_core.geometry.se3 import Pose, axis_angle_to_matrix, matrix_to_quat, rotation_angle

_AXES = {"x": np.array([1.0, 0.0, 0.0]), "y": np.array([0.0, 1.0, 0.0]), "z": np.array([0.0, 0.0, 1.0])}


def _signed_permutations() -> np.ndarray:
    """The 24 proper rotations among the 48 signed permutation matrices (the cube's group)."""
    mats = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            m = np.zeros((3, 3))
            for row, (col, s) in enumerate(zip(perm, signs)):
                m[row, col] = s
            if np.linalg.det(m) > 0:
                mats.append(m)
    return np.stack(mats)


def _half_turn(axis: np.ndarray) -> np.ndarray:
    return axis_angle_to_matrix(np.pi * axis)


@dataclass(frozen=True)
class Symmetry:
    """A symmetry group: finitely many rotations, or rotations about an axis (with or without a
    flip), or all of SO(3)."""

    name: str
    rotations: np.ndarray  # (K, 3, 3) the discrete part; identity alone for continuous groups
    axis: np.ndarray | None = None  # continuous rotation about this object-frame axis
    flip: bool = False  # with `axis`: also a half turn about an axis perpendicular to it
    full: bool = False  # every rotation (a sphere)

    @property
    def is_trivial(self) -> bool:
        return self.axis is None and not self.full and len(self.rotations) == 1

    @property
    def is_continuous(self) -> bool:
        return self.full or self.axis is not None


def _build_symmetries() -> dict[str, Symmetry]:
    eye = np.eye(3)[None]
    cube = _signed_permutations()
    out = {
        "none": Symmetry("none", eye),
        "cube": Symmetry("cube", cube),
        "box": Symmetry("box", np.stack([np.eye(3)] + [_half_turn(a) for a in _AXES.values()])),
        "sphere": Symmetry("sphere", eye, full=True),
    }
    for label, axis in _AXES.items():
        keeps_axis = np.abs(np.einsum("kij,j->ki", cube, axis) @ axis) > 0.5
        out[f"square-prism-{label}"] = Symmetry(f"square-prism-{label}", cube[keeps_axis])
        fixes_axis = np.einsum("kij,j->ki", cube, axis) @ axis > 0.5
        out[f"quarter-turns-{label}"] = Symmetry(f"quarter-turns-{label}", cube[fixes_axis])
        out[f"flip-{label}"] = Symmetry(f"flip-{label}", np.stack([np.eye(3), _half_turn(axis)]))
        out[f"axial-{label}"] = Symmetry(f"axial-{label}", eye, axis=axis)
        out[f"cylinder-{label}"] = Symmetry(f"cylinder-{label}", eye, axis=axis, flip=True)
    return out


SYMMETRIES: dict[str, Symmetry] = _build_symmetries()
SYMMETRY_NAMES: tuple[str, ...] = tuple(sorted(SYMMETRIES))


def box_rotations(extent: np.ndarray, tolerance: float = 0.05) -> np.ndarray:
    """(K, 3, 3) rotations of the cube group mapping an axis-aligned box of these extents onto
    itself about its centre (sides within `tolerance` x its longest count as equal); the
    identity first."""
    cube = SYMMETRIES["cube"].rotations
    extent = np.asarray(extent, np.float64)
    permuted = np.abs(np.einsum("kij,j->ki", cube, extent))
    same = np.all(np.abs(permuted - extent) <= tolerance * np.max(extent), axis=1)
    return cube[same]


def get_symmetry(name: str | Symmetry | None, where: str = "symmetry") -> Symmetry:
    """The symmetry called `name` (None or "" is `none`); a FociError names what is accepted."""
    if isinstance(name, Symmetry):
        return name
    if name is None or name == "":
        return SYMMETRIES["none"]
    try:
        return SYMMETRIES[name]
    except KeyError:
        raise FociError(f"{where}: unknown symmetry {name!r}; accepted: {', '.join(SYMMETRY_NAMES)}") from None


def _perpendicular(axis: np.ndarray) -> np.ndarray:
    other = _AXES["x"] if abs(axis[0]) < 0.9 else _AXES["y"]
    p = np.cross(axis, other)
    return p / np.linalg.norm(p)


def _axis_misalignment(delta: np.ndarray, axis: np.ndarray, flip: bool) -> np.ndarray:
    """Smallest angle of `delta @ Rot(axis, theta)` over theta: the angle between axis and
    delta @ axis (swing-twist decomposition); with `flip`, the axis may also come back reversed."""
    moved = delta @ axis
    cos = moved @ axis
    if flip:
        cos = np.abs(cos)
    return np.arccos(np.clip(cos, -1.0, 1.0))


def rotation_error(r_est: np.ndarray, r_true: np.ndarray, symmetry: str | Symmetry | None = None) -> np.ndarray:
    """Geodesic angle (radians) between (..., 3, 3) rotations, minimised over the symmetry group.

    Zero whenever `r_est = r_true @ g` for some g of the group.
    """
    sym = get_symmetry(symmetry)
    delta = np.swapaxes(np.asarray(r_true, dtype=np.float64), -1, -2) @ np.asarray(r_est, dtype=np.float64)
    if sym.full:
        return np.zeros(delta.shape[:-2])
    if sym.axis is not None:
        return _axis_misalignment(delta, sym.axis, sym.flip)
    # trace(delta @ g) for every g; the largest trace is the smallest angle.
    traces = np.einsum("...ij,kji->...k", delta, sym.rotations)
    cos = (traces.max(axis=-1) - 1.0) / 2.0
    return np.arccos(np.clip(cos, -1.0, 1.0))


def pose_error(estimate: Pose, truth: Pose, symmetry: str | Symmetry | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(translation error in metres, symmetry-folded rotation error in radians)."""
    trans = np.linalg.norm(estimate.translation - truth.translation, axis=-1)
    return trans, rotation_error(estimate.rotation, truth.rotation, symmetry)


def _twist_angle(delta: np.ndarray, axis: np.ndarray) -> float:
    """Angle of the rotation about `axis` contained in `delta` (the twist of swing-twist)."""
    q = matrix_to_quat(delta, "wxyz")
    return float(2.0 * np.arctan2(q[1:] @ axis, q[0]))


def equivalent_nearest(rotation: np.ndarray, reference: np.ndarray, symmetry: str | Symmetry | None) -> np.ndarray:
    """Of the rotations `rotation @ g` (g in the group) that look the same, the one nearest
    `reference`. Used to pick one consistent frame for a symmetric object (3x3 in, 3x3 out)."""
    sym = get_symmetry(symmetry)
    rotation = np.asarray(rotation, dtype=np.float64)
    reference = np.asarray(reference, dtype=np.float64)
    if sym.full:
        return reference.copy()
    if sym.axis is None:
        candidates = rotation @ sym.rotations
        return candidates[int(np.argmin(rotation_angle(reference.T @ candidates)))]
    starts = [rotation]
    if sym.flip:
        starts.append(rotation @ _half_turn(_perpendicular(sym.axis)))
    best, best_angle = rotation, np.inf
    for start in starts:
        # Undo the twist about the axis that separates `start` from `reference`.
        twist = _twist_angle(reference.T @ start, sym.axis)
        candidate = start @ axis_angle_to_matrix(-twist * sym.axis)
        angle = float(rotation_angle(reference.T @ candidate))
        if angle < best_angle:
            best, best_angle = candidate, angle
    return best


def fold_pose(pose: Pose, reference: Pose, symmetry: str | Symmetry | None) -> Pose:
    """`pose` with its rotation replaced by the symmetric equivalent nearest `reference`'s."""
    return Pose.from_rt(equivalent_nearest(pose.rotation, reference.rotation, symmetry), pose.translation)


def upright_turns(pose: Pose, symmetry: str | Symmetry | None, tolerance_deg: float = 10.0) -> list[Pose]:
    """The world-frame motions W that carry an object at `pose` onto itself and keep the world's
    vertical: W @ pose = pose @ g with g in the group, W a rotation about the vertical through the
    object's origin. Identity first, then by angle (a cube's quarter turns, then its half turn).
    A grasp turned by W holds the same object as the unturned one, from another side.

    A continuous symmetry whose axis stands vertical gives the quarter turns about it (any angle
    would do; four are what a grasp can use). `tolerance_deg`: how far from vertical the axis of
    a turn may be when the estimate leans a little."""
    sym = get_symmetry(symmetry)
    rotation = np.asarray(pose.rotation, dtype=np.float64)
    up = np.array([0.0, 0.0, 1.0])
    cos_tol = np.cos(np.radians(tolerance_deg))
    if sym.full:
        worlds = [axis_angle_to_matrix(a * up) for a in (0.0, np.pi / 2, -np.pi / 2, np.pi)]
    elif sym.axis is not None:
        axis = rotation @ sym.axis
        if abs(axis @ up) < cos_tol:
            worlds = [np.eye(3)]
        else:
            worlds = [axis_angle_to_matrix(a * axis) for a in (0.0, np.pi / 2, -np.pi / 2, np.pi)]
    else:
        worlds = [rotation @ g @ rotation.T for g in sym.rotations]
        worlds = [w for w in worlds if w[:, 2] @ up >= cos_tol]
    worlds.sort(key=lambda w: float(rotation_angle(w)))
    centre = np.asarray(pose.translation, dtype=np.float64)
    return [Pose.from_rt(w, centre - w @ centre) for w in worlds]


def nearest_to_seen(poses: list[Pose], seen: list[np.ndarray]) -> Pose:
    """Of `poses` that explain a picture alike (a pose estimate and its `info["ties"]`), the one
    whose rotation is nearest one of `seen` (3x3: the object's rotations where the demos found it
    at their start). A peg repainted has two ends alike; the demos say which way it lies."""
    if not seen or len(poses) < 2:
        return poses[0]
    angles = [min(float(rotation_angle(p.rotation.T @ np.asarray(r, float))) for r in seen) for p in poses]
    return poses[int(np.argmin(angles))]
