"""Exact penalised segmentation under ruptures' RBF kernel cost, by dynamic programming.

Minimises the same objective as `ruptures.Pelt(model="rbf")`: the sum over pieces of the RBF
cost (kernel bandwidth by the median heuristic, kernel values clipped as ruptures clips them)
plus `pen` per piece, with the same candidate positions (multiples of `jump`, pieces of at least
`min_size`). The costs of all pieces come at once from 2-D prefix sums of the Gram matrix, and each
step of the recursion is one vectorised minimum over all earlier candidates, so no pruning is
needed for demo-sized windows (a 150-frame window takes about a millisecond).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.distance import pdist, squareform


def rbf_gram(signal: np.ndarray) -> np.ndarray:
    sq = pdist(signal, metric="sqeuclidean")
    median = float(np.median(sq)) if sq.size else 0.0
    gamma = 1.0 / median if median != 0 else 1.0
    return np.exp(-squareform(np.clip(sq * gamma, 1e-2, 1e2)))  # diagonal: exp(-0) = 1


def optimal_breakpoints(signal: np.ndarray, pen: float, min_size: int = 2, jump: int = 1) -> list[int]:
    """Ends of the optimal pieces of an (n, d) signal (the last is n), as ruptures returns them."""
    x = np.asarray(signal, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    n = len(x)
    gram = rbf_gram(x)
    prefix = np.zeros((n + 1, n + 1))
    prefix[1:, 1:] = gram.cumsum(0).cumsum(1)
    diag = np.concatenate([[0.0], np.cumsum(np.diag(gram))])

    # candidate piece boundaries: 0, multiples of `jump` from `min_size` on, and n
    cand = np.array([0] + [k for k in range(0, n, jump) if k >= min_size] + [n])
    s_, t_ = cand[:, None], cand[None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        block = prefix[t_, t_] - prefix[s_, t_] - prefix[t_, s_] + prefix[s_, s_]
        cost = (diag[t_] - diag[s_]) - block / (t_ - s_)  # cost[i, j]: piece cand[i]..cand[j]
    best = np.full(len(cand), np.inf)
    best[0] = 0.0
    back = np.zeros(len(cand), dtype=int)
    for j in range(1, len(cand)):
        m = int(np.searchsorted(cand, cand[j] - min_size, side="right"))  # starts far enough back
        if m == 0:
            continue
        total = best[:m] + cost[:m, j] + pen
        k = int(np.argmin(total))  # the first (earliest) of equal minima, as ruptures picks
        best[j], back[j] = total[k], k
    out = []
    j = len(cand) - 1
    while j > 0:
        out.append(int(cand[j]))
        j = int(back[j])
    return out[::-1]
