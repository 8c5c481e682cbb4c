"""Penalised change-point detection with an RBF kernel cost (ruptures), and the penalty scaling.

All backends minimise the same objective, sum of within-piece RBF costs + pen * (#pieces), with
the kernel bandwidth from the median heuristic of the window's signal:
- "exact": `exact_cpd` (NumPy dynamic programming on prefix sums), candidates every `jump`
  frames; finds the same change points as ruptures' Pelt, more than 10x faster;
- "pelt": `ruptures.Pelt(model="rbf")` in Python, candidates every `jump` frames;
- "kernelcpd": `ruptures.KernelCPD(kernel="rbf")`, PELT in C, every frame a candidate; fastest,
  but on some windows it returns a segmentation whose objective is slightly above Pelt's optimum
  (see benchmarks/segmentation.py), so it is not the default.
Change points are returned as frame indices into the signal (the first frame of a new piece),
without the signal's end.
"""

from __future__ import annotations

import math

import numpy as np

# KernelCPD rejects pen <= 0; beta = 0 (in a penalty sweep) is run at this positive penalty
# by every backend, far below any piece cost, so it behaves as "no penalty".
_MIN_PENALTY = 1e-9


def penalty_value(beta: float, n_frames: int, n_dims: int, short_window: int = 50) -> float:
    """beta * ln(n) * dims, halved for windows shorter than `short_window` (reference scaling)."""
    scale = 0.5 if n_frames < short_window else 1.0
    return beta * scale * math.log(max(n_frames, 2)) * n_dims


def _solve(signal: np.ndarray, pen: float, min_size: int, jump: int, backend: str) -> list[int]:
    pen = max(pen, _MIN_PENALTY)
    if backend == "exact":
        from .exact_cpd import optimal_breakpoints

        bkps = optimal_breakpoints(signal, pen, min_size, jump)
    else:
        import ruptures as rpt

        if backend == "kernelcpd":
            algo = rpt.KernelCPD(kernel="rbf", min_size=min_size)
        else:
            algo = rpt.Pelt(model="rbf", min_size=min_size, jump=jump)
        bkps = algo.fit(signal).predict(pen=pen)
    return [int(b) for b in bkps if b < len(signal)]


def detect_change_points(
    signal: np.ndarray,
    beta: float,
    *,
    min_size: int = 3,
    jump: int = 1,
    backend: str = "auto",
    short_window: int = 50,
    retry_factor: float = 0.3,
    retry_min_frames: int = 20,
) -> list[int]:
    """Change points of an (n, d) signal; [] when the window is too short or none is found.

    When the first solve finds none and the window has at least `retry_min_frames` frames, it
    is solved once more at `retry_factor` times the penalty.
    """
    x = np.ascontiguousarray(signal, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    n, dims = x.shape
    if n < 2 * min_size:
        return []
    if backend == "auto":
        backend = "exact"
    pen = penalty_value(beta, n, dims, short_window)
    found = _solve(x, pen, min_size, jump, backend)
    if not found and n >= retry_min_frames:
        found = _solve(x, pen * retry_factor, min_size, jump, backend)
    return found
