"""Cross-demonstration spread of pose trajectories: translation (cm) and rotation (deg) std.

Each demo contributes one trajectory of n poses at the same normalised times. At waypoint k the
translation std is the RMS distance of the demos' positions to their mean (sqrt of the trace of
the covariance); the rotation std is the RMS geodesic angle to their chordal mean rotation. Both
are averaged over the n waypoints.

Symmetric objects: a pose of a symmetric object is only defined up to its symmetry group
(`foci_core.geometry.symmetry`), so before comparing relative trajectories each demo's is re-expressed in
the equivalent object frame nearest the first demo's (chosen at the goal waypoint, then applied
to the whole trajectory). Rotation spread is undefined (None) when an object has a continuous
symmetry, as in the paper's table ("—").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from foci_core.geometry.se3 import Pose, rotation_angle
from foci_core.geometry.symmetry import Symmetry, equivalent_nearest, get_symmetry


@dataclass(frozen=True)
class Spread:
    translation_cm: float
    rotation_deg: float | None

    def to_dict(self) -> dict[str, float | None]:
        return {
            "translation_cm": round(self.translation_cm, 4),
            "rotation_deg": None if self.rotation_deg is None else round(self.rotation_deg, 4),
        }


def _project_to_so3(m: np.ndarray) -> np.ndarray:
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt))
    return u @ np.diag([1.0, 1.0, d]) @ vt


def trajectory_spread(trajectories: list[Pose], with_rotation: bool = True) -> Spread:
    """Spread of D trajectories of n poses each (at matching normalised times)."""
    if len(trajectories) < 2:
        raise ValueError("spread needs at least two trajectories")
    m = np.stack([t.matrix for t in trajectories])  # (D, n, 4, 4)
    pos = m[..., :3, 3]
    centred = pos - pos.mean(axis=0, keepdims=True)
    trans = np.sqrt((centred**2).sum(-1).mean(axis=0))  # (n,)
    rot = None
    if with_rotation:
        rots = m[..., :3, :3]
        means = np.stack([_project_to_so3(r) for r in rots.mean(axis=0)])  # (n, 3, 3)
        angles = rotation_angle(np.swapaxes(means, -1, -2)[None] @ rots)  # (D, n)
        rot = float(np.degrees(np.sqrt((angles**2).mean(axis=0))).mean())
    return Spread(float(trans.mean() * 100.0), rot)


def fold_relative(
    rel: Pose, reference: Pose, source_symmetry: str | Symmetry | None, target_symmetry: str | Symmetry | None
) -> Pose:
    """`rel` (n,) = T_tgt^-1 T_src, re-expressed in the symmetric-equivalent frames of target and
    source that bring its last pose nearest `reference`'s last pose."""
    tgt, src = get_symmetry(target_symmetry), get_symmetry(source_symmetry)
    out = rel
    if not tgt.is_trivial:
        # T_tgt g is as valid as T_tgt: rel becomes g^-1 rel; pick g by the goal rotations
        r_goal, r_ref = out.rotation[-1], reference.rotation[-1]
        g = r_goal @ equivalent_nearest(r_goal.T, r_ref.T, tgt)
        out = Pose.from_rt(g.T) @ out
    if not src.is_trivial:
        r_goal, r_ref = out.rotation[-1], reference.rotation[-1]
        h = r_goal.T @ equivalent_nearest(r_goal, r_ref, src)
        out = out @ Pose.from_rt(h)
    return out


def relative_spread(
    trajectories: list[Pose], source_symmetry: str | None = None, target_symmetry: str | None = None
) -> Spread:
    """Spread of relative trajectories, folded under the objects' symmetries first."""
    src, tgt = get_symmetry(source_symmetry), get_symmetry(target_symmetry)
    reference = trajectories[0]
    folded = [reference] + [fold_relative(t, reference, src, tgt) for t in trajectories[1:]]
    continuous = src.is_continuous or tgt.is_continuous
    return trajectory_spread(folded, with_rotation=not continuous)
