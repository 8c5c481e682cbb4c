"""Time parameterisation of joint paths within velocity and acceleration limits.

`toppra_retime` fits a cubic spline through the (densified) path and runs TOPP-RA, which is
near time-optimal but lets the motion round the path's corners slightly. `stop_at_corners_retime`
follows the piecewise-linear path exactly, with a trapezoidal velocity profile per segment that
stops at every vertex: slower, and used when the rounded motion is not collision-free.
"""

from __future__ import annotations

import numpy as np


def densify(path: np.ndarray, max_step: float) -> np.ndarray:
    """Insert points so that no joint moves more than `max_step` between consecutive points."""
    path = np.asarray(path, dtype=np.float64)
    out = [path[0]]
    for a, b in zip(path[:-1], path[1:]):
        n = max(1, int(np.ceil(np.max(np.abs(b - a)) / max_step)))
        for k in range(1, n + 1):
            out.append(a + (b - a) * (k / n))
    return np.asarray(out)


def _dedupe(path: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    keep = [path[0]]
    for q in path[1:]:
        if np.max(np.abs(q - keep[-1])) > tol:
            keep.append(q)
    return np.asarray(keep)


def toppra_retime(
    path: np.ndarray, vmax: np.ndarray, amax: np.ndarray, dt: float, knot_step: float = 0.05, grid_max: int = 200
) -> np.ndarray | None:
    """Positions sampled every `dt` s, from rest to rest; None if TOPP-RA finds no profile."""
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    path = _dedupe(np.asarray(path, dtype=np.float64))
    if len(path) == 1:
        return path.copy()
    dense = densify(path, knot_step)  # keeps every vertex: tracked waypoints stay knots
    seg = np.linalg.norm(np.diff(dense, axis=0), axis=1)
    ss = np.concatenate([[0.0], np.cumsum(seg)])
    ss /= ss[-1]
    # "natural" ends: a clamped spline has zero path derivative at the ends, where TOPP-RA's
    # grid then yields near-zero speeds and durations a hundred times too long
    spline = ta.SplineInterpolator(ss, dense, bc_type="natural")
    instance = algo.TOPPRA(
        [
            constraint.JointVelocityConstraint(np.stack([-vmax, vmax], axis=1)),
            constraint.JointAccelerationConstraint(np.stack([-amax, amax], axis=1)),
        ],
        spline,
        parametrizer="ParametrizeConstAccel",
        # a fixed, modest grid: TOPP-RA's own proposal refines long paths to thousands of points
        gridpoints=np.linspace(0.0, 1.0, int(np.clip(2 * len(dense), 50, grid_max))),
    )
    traj = instance.compute_trajectory(0.0, 0.0)
    if traj is None:
        return None
    n = max(1, int(np.ceil(traj.duration / dt)))
    ts = np.linspace(0.0, traj.duration, n + 1)
    q = np.asarray(traj(ts))
    q[0], q[-1] = path[0], path[-1]
    return q


def stop_at_corners_retime(path: np.ndarray, vmax: np.ndarray, amax: np.ndarray, dt: float) -> np.ndarray:
    """Exact path following: per segment a trapezoid (or triangle) profile from rest to rest."""
    path = _dedupe(np.asarray(path, dtype=np.float64))
    out = [path[0]]
    for a, b in zip(path[:-1], path[1:]):
        d = b - a
        moving = np.abs(d) > 0
        # the slowest joint decides: scalar s in [0, 1] with ds/dt <= v, d2s/dt2 <= acc
        v = float(np.min(vmax[moving] / np.abs(d[moving])))
        acc = float(np.min(amax[moving] / np.abs(d[moving])))
        t_acc = v / acc
        if acc * t_acc**2 >= 1.0:  # never reaches full speed: triangle
            t_acc = np.sqrt(1.0 / acc)
            v = acc * t_acc
            total = 2 * t_acc
        else:
            total = 2 * t_acc + (1.0 - acc * t_acc**2) / v
        n = max(1, int(np.ceil(total / dt)))
        for t in np.linspace(0.0, total, n + 1)[1:]:
            if t < t_acc:
                s = 0.5 * acc * t**2
            elif t > total - t_acc:
                s = 1.0 - 0.5 * acc * (total - t) ** 2
            else:
                s = 0.5 * acc * t_acc**2 + v * (t - t_acc)
            out.append(a + d * min(max(s, 0.0), 1.0))
    return np.asarray(out)
