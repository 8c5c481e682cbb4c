"""Joint-space RRT-Connect (Kuffner & LaValle, 2000) and random shortcut smoothing.

Both work on callbacks only (`edge_free(a, b)`: is the straight motion a -> b collision-free), so
they know nothing about robots or FCL and can be tested on plain geometric problems.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

EdgeCheck = Callable[[np.ndarray, np.ndarray], bool]


class _Tree:
    def __init__(self, root: np.ndarray, capacity: int = 1024):
        self.nodes = np.empty((capacity, root.shape[0]))
        self.parents = np.empty(capacity, dtype=np.int64)
        self.nodes[0], self.parents[0], self.size = root, -1, 1

    def add(self, q: np.ndarray, parent: int) -> int:
        if self.size == len(self.nodes):
            self.nodes = np.concatenate([self.nodes, np.empty_like(self.nodes)])
            self.parents = np.concatenate([self.parents, np.empty_like(self.parents)])
        self.nodes[self.size], self.parents[self.size] = q, parent
        self.size += 1
        return self.size - 1

    def nearest(self, q: np.ndarray) -> int:
        return int(np.argmin(np.sum((self.nodes[: self.size] - q) ** 2, axis=1)))

    def branch(self, index: int) -> list[np.ndarray]:
        """Nodes from the root to `index`."""
        out = []
        while index >= 0:
            out.append(self.nodes[index].copy())
            index = int(self.parents[index])
        return out[::-1]


@dataclass
class RrtOutcome:
    path: list[np.ndarray] | None
    iterations: int
    nodes: int
    timed_out: bool


_TRAPPED, _ADVANCED, _REACHED = 0, 1, 2


def _extend(tree: _Tree, target: np.ndarray, step: float, edge_free: EdgeCheck) -> tuple[int, int]:
    near = tree.nearest(target)
    q_near = tree.nodes[near]
    delta = target - q_near
    dist = float(np.linalg.norm(delta))
    reached = dist <= step
    q_new = target if reached else q_near + delta * (step / dist)
    if not edge_free(q_near, q_new):
        return _TRAPPED, -1
    idx = tree.add(q_new, near)
    return (_REACHED if reached else _ADVANCED), idx


def _connect(tree: _Tree, target: np.ndarray, step: float, edge_free: EdgeCheck) -> tuple[int, int]:
    status, idx = _ADVANCED, -1
    while status == _ADVANCED:
        status, new_idx = _extend(tree, target, step, edge_free)
        if status != _TRAPPED:
            idx = new_idx
    return status, idx


def rrt_connect(
    start: np.ndarray,
    goals: list[np.ndarray],
    sample: Callable[[], np.ndarray],
    edge_free: EdgeCheck,
    step: float,
    max_iterations: int,
    deadline: float | None = None,
    try_direct: bool = True,
) -> RrtOutcome:
    """A path from `start` to any of `goals` (all assumed collision-free, preferred first), or None.

    The goal tree is rooted at every goal at once (a forest with one virtual root), so an
    unreachable IK solution does not stall the search while another is reachable.
    """
    start = np.asarray(start, dtype=np.float64)
    # Only the first (preferred, e.g. nearest) goal is tried directly: a straight line to a far
    # goal would win over a short detour to the near one.
    if try_direct and edge_free(start, goals[0]):
        return RrtOutcome([start.copy(), np.asarray(goals[0], dtype=np.float64).copy()], 0, 2, False)
    tree_a = _Tree(start)
    tree_b = _Tree(np.asarray(goals[0], dtype=np.float64))
    for g in goals[1:]:
        tree_b.add(np.asarray(g, dtype=np.float64), -1)
    a_is_start = True
    for it in range(1, max_iterations + 1):
        if deadline is not None and time.perf_counter() > deadline:
            return RrtOutcome(None, it, tree_a.size + tree_b.size, True)
        q_rand = sample()
        status, idx = _extend(tree_a, q_rand, step, edge_free)
        if status != _TRAPPED:
            q_new = tree_a.nodes[idx]
            status_b, idx_b = _connect(tree_b, q_new, step, edge_free)
            if status_b == _REACHED:
                branch_a, branch_b = tree_a.branch(idx), tree_b.branch(idx_b)
                if not a_is_start:
                    branch_a, branch_b = branch_b, branch_a
                # branch_b runs root(goal) -> meeting point; drop the duplicated meeting node
                path = branch_a + branch_b[::-1][1:]
                return RrtOutcome(path, it, tree_a.size + tree_b.size, False)
        tree_a, tree_b = tree_b, tree_a
        a_is_start = not a_is_start
    return RrtOutcome(None, max_iterations, tree_a.size + tree_b.size, False)


def path_length(path: np.ndarray) -> float:
    path = np.asarray(path)
    return float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))


def greedy_vertex_shortcut(path: list[np.ndarray], edge_free: EdgeCheck) -> list[np.ndarray]:
    """From each kept vertex, jump to the farthest later vertex a free straight edge reaches."""
    pts = [np.asarray(p, dtype=np.float64) for p in path]
    out, i = [pts[0]], 0
    while i < len(pts) - 1:
        j = len(pts) - 1
        while j > i + 1 and not edge_free(pts[i], pts[j]):
            j -= 1
        out.append(pts[j])
        i = j
    return out


def shortcut(
    path: list[np.ndarray],
    edge_free: EdgeCheck,
    iterations: int,
    rng: np.random.Generator,
    deadline: float | None = None,
    patience: int = 20,
) -> np.ndarray:
    """Shortcutting: a greedy pass over the vertices, then random shortcuts between two random
    points of the path where the straight edge is free.

    Random points are drawn anywhere along the path (not only at vertices), which removes the
    RRT's zig-zags far better than vertex-only shortcuts; the random phase ends after
    `iterations` tries or `patience` failures in a row. Collinear vertices are dropped.
    """
    pts = greedy_vertex_shortcut(path, edge_free) if len(path) > 2 else list(path)
    failures = 0
    for _ in range(iterations):
        if failures >= patience:
            break
        if len(pts) < 3 or (deadline is not None and time.perf_counter() > deadline):
            break
        arr = np.asarray(pts)
        seg = np.linalg.norm(np.diff(arr, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        if cum[-1] <= 0:
            break
        s0, s1 = np.sort(rng.uniform(0.0, cum[-1], size=2))
        i0 = min(int(np.searchsorted(cum, s0, side="right")) - 1, len(seg) - 1)
        i1 = min(int(np.searchsorted(cum, s1, side="right")) - 1, len(seg) - 1)
        if i0 == i1:
            continue
        q0 = arr[i0] + (arr[i0 + 1] - arr[i0]) * ((s0 - cum[i0]) / max(seg[i0], 1e-12))
        q1 = arr[i1] + (arr[i1 + 1] - arr[i1]) * ((s1 - cum[i1]) / max(seg[i1], 1e-12))
        if edge_free(q0, q1):
            pts = pts[: i0 + 1] + [q0, q1] + pts[i1 + 1 :]
            failures = 0
        else:
            failures += 1
    return _drop_collinear(np.asarray(pts))


def _drop_collinear(path: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    keep = [path[0]]
    for k in range(1, len(path) - 1):
        a, b, c = keep[-1], path[k], path[k + 1]
        ab, bc = b - a, c - b
        if np.linalg.norm(ab) < tol:
            continue
        cross = np.linalg.norm(ab) * np.linalg.norm(bc) - float(ab @ bc)
        if cross > tol:
            keep.append(b)
    keep.append(path[-1])
    return np.asarray(keep)
