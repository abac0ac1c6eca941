"""`swarm.assignment.linear_sum_assignment`: scipy's answer, ties included, without scipy.

scipy stays the reference here (it is a dependency of the project for its k-d tree); the
episodes, benches and tables were made with scipy's assignments, and the same pairs keep
them what they were."""
from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment as scipy_lsap

from swarm.assignment import linear_sum_assignment


def _matrices(rng: np.random.Generator, n: int):
    """Random shapes up to 13 x 13 (wide, square, tall), of six kinds, three with ties."""
    for trial in range(n):
        rows, cols = (int(x) for x in rng.integers(1, 14, size=2))
        kind = trial % 6
        if kind == 0:
            yield rng.random((rows, cols))
        elif kind == 1:  # small integers: many ties
            yield rng.integers(0, 4, (rows, cols)).astype(float)
        elif kind == 2:  # all one value
            yield np.full((rows, cols), 3.0)
        elif kind == 3:  # negative and large
            yield rng.normal(size=(rows, cols)) * 1e3 - 500
        elif kind == 4:  # distances to points half of which coincide, as ring slots can
            p, q = rng.random((rows, 2)) * 10, rng.random((cols, 2)) * 10
            q[: cols // 2] = q[0]
            yield np.sqrt(((p[:, None] - q[None]) ** 2).sum(-1))
        else:  # decimal steps, ties that are inexact in binary
            yield rng.integers(0, 3, (rows, cols)) * 0.1


def test_the_pairs_are_scipys_on_random_integer_constant_and_tied_matrices():
    for c in _matrices(np.random.default_rng(7), 4000):
        want, got = scipy_lsap(c), linear_sum_assignment(c)
        assert np.array_equal(want[0], got[0]) and np.array_equal(want[1], got[1]), c
        assert got[0].dtype == np.int64 and got[1].dtype == np.int64


def test_the_pairs_are_scipys_on_larger_matrices():
    rng = np.random.default_rng(3)
    for c in (rng.random((60, 200)), rng.random((200, 60)),
              rng.integers(0, 5, (40, 40)).astype(float)):
        want, got = scipy_lsap(c), linear_sum_assignment(c)
        assert np.array_equal(want[0], got[0]) and np.array_equal(want[1], got[1])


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

