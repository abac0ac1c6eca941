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
    """The column of each row of a wide (rows <= columns) cost matrix."""
    n_rows, n_cols = c.shape
    u, v = np.zeros(n_rows), np.zeros(n_cols)
    col_of = np.full(n_rows, -1, np.int64)
    row_of = np.full(n_cols, -1, np.int64)
    via = np.full(n_cols, -1, np.int64)  # the row each column's shortest path came from
    for start in range(n_rows):
        dist = np.full(n_cols, np.inf)
        rows_seen = np.zeros(n_rows, bool)
        cols_seen = np.zeros(n_cols, bool)
        left = list(range(n_cols - 1, -1, -1))  # the columns not yet on a path, scan order
        i, reach = start, 0.0
        while True:
            rows_seen[i] = True
            cols = np.array(left)
            reduced = reach + c[i, cols] - u[i] - v[cols]
            shorter = reduced < dist[cols]
            nearer = cols[shorter]
            dist[nearer] = reduced[shorter]
            via[nearer] = i
            d = dist[cols]
            reach = float(d.min())
            ties = np.flatnonzero(d == reach)
            free = ties[row_of[cols[ties]] == -1]
            pos = int(free[-1] if len(free) else ties[0])
            j = int(cols[pos])
            cols_seen[j] = True
            left[pos] = left[-1]
            left.pop()
            if row_of[j] == -1:
                break
            i = int(row_of[j])
        # the dual variables, then the path's assignments flipped
        u[start] += reach
        others = rows_seen.copy()
        others[start] = False
        u[others] += reach - dist[col_of[others]]
        v[cols_seen] -= reach - dist[cols_seen]
        while True:
            i = int(via[j])
            row_of[j] = i
            col_of[i], j = j, int(col_of[i])
            if i == start:
                break
    return col_of
