"""`swarm.linear_assignment.linear_sum_assignment`: scipy's answer, ties included, without scipy.

The episodes, benches and tables were made with scipy 1.17's assignments, and the same
pairs keep them what they were. Where a matrix has one optimum, any scipy must agree, and
the tests compare with the installed one. Where costs tie, scipy's pick is a detail of its
release (a later one breaks some ties the other way), so tied matrices are compared with
the pairs scipy 1.17.1 gave, frozen in `linear_assignment_ties.json` beside this file
(`python -m tests.unit.test_linear_assignment` wrote it, and rewrites it from the installed
scipy)."""
from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest

from swarm.linear_assignment import linear_sum_assignment

TIES = Path(__file__).with_name("linear_assignment_ties.json")


def _tied(rng: np.random.Generator, n: int) -> list[np.ndarray]:
    """Matrices up to 9 x 9 (wide, square, tall) whose costs tie: small integers, one
    value, decimal steps (inexact in binary), distances to points half of which coincide
    (as ring slots can)."""
    out = []
    for trial in range(n):
        rows, cols = (int(x) for x in rng.integers(1, 10, size=2))
        kind = trial % 4
        if kind == 0:
            out.append(rng.integers(0, 4, (rows, cols)).astype(float))
        elif kind == 1:
            out.append(np.full((rows, cols), 3.0))
        elif kind == 2:
            out.append(rng.integers(0, 3, (rows, cols)) * 0.1)
        else:
            p, q = rng.integers(0, 6, (rows, 2)), rng.integers(0, 6, (cols, 2)).astype(float)
            q[: cols // 2] = q[0]
            out.append(np.sqrt(((p[:, None] - q[None]) ** 2).sum(-1)))
    return out


def test_the_pairs_are_scipys_where_the_optimum_is_one():
    from scipy.optimize import linear_sum_assignment as scipy_lsap

    rng = np.random.default_rng(7)
    for trial in range(2000):
        rows, cols = (int(x) for x in rng.integers(1, 14, size=2))
        c = rng.random((rows, cols)) if trial % 2 else rng.normal(size=(rows, cols)) * 1e3
        want, got = scipy_lsap(c), linear_sum_assignment(c)
        assert np.array_equal(want[0], got[0]) and np.array_equal(want[1], got[1]), c
        assert got[0].dtype == np.int64 and got[1].dtype == np.int64
    for c in (rng.random((60, 200)), rng.random((200, 60))):
        want, got = scipy_lsap(c), linear_sum_assignment(c)
        assert np.array_equal(want[0], got[0]) and np.array_equal(want[1], got[1])


def test_tied_costs_get_scipy_1_17s_pairs():
    cases = json.loads(TIES.read_text())
    assert len(cases) == 600
    for case in cases:
        rows, cols = linear_sum_assignment(np.array(case["cost"], dtype=float))
        assert rows.tolist() == case["rows"] and cols.tolist() == case["cols"], case["cost"]


def test_the_cost_is_the_least_of_every_assignment():
    """Checked by exhaustion, independently of scipy."""
    rng = np.random.default_rng(11)
    for _ in range(300):
        rows, cols = (int(x) for x in rng.integers(1, 6, size=2))
        c = rng.integers(0, 6, (rows, cols)).astype(float) + rng.random((rows, cols)) * 0.01
        r, k = linear_sum_assignment(c)
        assert len(r) == min(rows, cols) == len(set(r)) == len(set(k))
        assert list(r) == sorted(r)
        if rows <= cols:
            best = min(sum(c[i, p[i]] for i in range(rows))
                       for p in itertools.permutations(range(cols), rows))
        else:
            best = min(sum(c[p[j], j] for j in range(cols))
                       for p in itertools.permutations(range(rows), cols))
        assert c[r, k].sum() == pytest.approx(best, abs=1e-12)


def test_bad_costs_are_one_clear_error_and_empty_is_empty():
    with pytest.raises(ValueError, match="2-D"):
        linear_sum_assignment(np.zeros(3))
    with pytest.raises(ValueError, match="infinite or NaN"):
        linear_sum_assignment(np.array([[0.0, np.nan], [1.0, 2.0]]))
    with pytest.raises(ValueError, match="infinite or NaN"):
        linear_sum_assignment(np.array([[0.0, np.inf]]))
    r, k = linear_sum_assignment(np.zeros((0, 4)))
    assert r.shape == k.shape == (0,)


if __name__ == "__main__":  # the frozen pairs of tied matrices, from the installed scipy
    import scipy
    from scipy.optimize import linear_sum_assignment as scipy_lsap

    frozen = []
    for c in _tied(np.random.default_rng(5), 600):
        r, k = scipy_lsap(c)
        frozen.append({"cost": c.tolist(), "rows": r.tolist(), "cols": k.tolist()})
    TIES.write_text(json.dumps(frozen, separators=(",", ":")) + "\n")
    print(f"wrote {len(frozen)} cases from scipy {scipy.__version__} to {TIES}")
