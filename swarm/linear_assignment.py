"""The linear sum assignment of a small cost matrix, without scipy.

`linear_sum_assignment(cost)` returns what scipy 1.17's `linear_sum_assignment` returns:
the same pairs, ties included, in the same order, whatever scipy is installed. The ring
slots, the scouts' cells and the GMM's relabelling (`swarm.tasks`, `swarm.world.knowledge`)
assign at most a few dozen rows a step, too few to pay for importing scipy.optimize in
every process that plans a motion.

The method is the shortest augmenting path one (D. F. Crouse, "On implementing 2D
rectangular assignment algorithms", IEEE TAES 52(4), 2016), in the order scipy's solver
takes its steps (scipy 1.17's: a later release shifts the costs by their minimum first,
which can break a tie the other way): one row at a time, each reduced cost
computed as `((min + c) - u_i) - v_j`, columns scanned from the last to the first with a
removed column's place taken by the last one left, and among the columns at the least
path cost the last one still unassigned, else the first. Every comparison is then between
the same doubles as scipy's, so the answer is scipy 1.17's bit for bit (tests/unit/
test_linear_assignment.py checks it against the installed scipy where the optimum is one, and on
600 tied matrices against the pairs scipy 1.17.1 gave).
"""
from __future__ import annotations

import numpy as np

__all__ = ["linear_sum_assignment"]


def linear_sum_assignment(cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of a minimum-cost assignment of `cost`'s rows to its columns (each row
    or column used at most once, min(shape) pairs, rows increasing). ValueError for a cost
    that is not a 2-D array of finite numbers."""
    c = np.asarray(cost, dtype=np.float64)
    if c.ndim != 2:
        raise ValueError(f"the cost matrix must be 2-D, got shape {c.shape}")
    if c.size == 0:
        return np.empty(0, np.int64), np.empty(0, np.int64)
    if not np.isfinite(c).all():
        raise ValueError("the cost matrix has an infinite or NaN entry")
    tall = c.shape[1] < c.shape[0]
    if tall:  # one row per column of the original: every row is assigned
        c = c.T
    col_of = _assign(c)
    if tall:
        order = np.argsort(col_of)
        return col_of[order], order.astype(np.int64)
    return np.arange(len(col_of), dtype=np.int64), col_of


def _assign(c: np.ndarray) -> np.ndarray:
    """The column of each row of a wide (rows <= columns) cost matrix.

    Over Python floats rather than numpy arrays: the matrices are a few dozen wide, where
    a numpy call costs more than the arithmetic, and the doubles and every comparison are
    the same (each reduced cost is `((reach + c) - u_i) - v_j`, as before)."""
    n_rows, n_cols = c.shape
    cost: list[list[float]] = c.tolist()
    inf = float("inf")
    u, v = [0.0] * n_rows, [0.0] * n_cols
    col_of, row_of = [-1] * n_rows, [-1] * n_cols
    via = [-1] * n_cols  # the row each column's shortest path came from
    for start in range(n_rows):
        dist = [inf] * n_cols
        rows_seen = [False] * n_rows
        cols_seen = [False] * n_cols
        left = list(range(n_cols - 1, -1, -1))  # the columns not yet on a path, scan order
        i, reach = start, 0.0
        while True:
            rows_seen[i] = True
            row, ui = cost[i], u[i]
            for j in left:
                reduced = reach + row[j] - ui - v[j]
                if reduced < dist[j]:
                    dist[j] = reduced
                    via[j] = i
            d = [dist[j] for j in left]
            reach = min(d)
            ties = [p for p, x in enumerate(d) if x == reach]
            free = [p for p in ties if row_of[left[p]] == -1]
            pos = free[-1] if free else ties[0]
            j = left[pos]
            cols_seen[j] = True
            left[pos] = left[-1]
            left.pop()
            if row_of[j] == -1:
                break
            i = row_of[j]
        # the dual variables, then the path's assignments flipped
        u[start] += reach
        for r in range(n_rows):
            if rows_seen[r] and r != start:
                u[r] += reach - dist[col_of[r]]
        for k in range(n_cols):
            if cols_seen[k]:
                v[k] -= reach - dist[k]
        while True:
            i = via[j]
            row_of[j] = i
            col_of[i], j = j, col_of[i]
            if i == start:
                break
    return np.array(col_of, dtype=np.int64)
