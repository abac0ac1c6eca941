"""A task's factor in fast-max-sum: the messages f_m sends to the robots capable of m.

Max-sum on the robot-task factor graph (docs/baselines.md) with every variable's message to
task m reduced to one number, delta_j = q_j(joins m) - max over its other values (<= 0):
f_m only sees *whether* a robot joins m, so that difference is all the factor needs (the
fast-max-sum reduction of Ramchurn et al. 2010 and Macarthur et al. 2011). The factor
answers robot i with one number too,

    r_i = max_A [f(A + i) + delta(A)] - max_A [f(A) + delta(A)],  A over the others,

i's value of joining m against staying out. The maxima are exact by enumerating all 2^s
coalitions of a scope of s <= `exact_scope` robots (2^s evaluations of f, once). Above
that they are approximated on the prefixes of the scope sorted by f({j}) + delta_j (best
first): O(s log s) to sort and 5 s + 1 evaluations of f per round (`_prefixes`).
"""
from __future__ import annotations

from functools import cached_property

import numpy as np

from swarm import numerics as nm
from swarm.model.utility import Utility

EXACT_SCOPE = 10


class TaskFactor:
    """f_m over its scope: the robots capable of task m (in one radio component)."""

    def __init__(self, task: int, scope: np.ndarray, utility: Utility,
                 exact_scope: int = EXACT_SCOPE) -> None:
        self.task = task
        self.scope = np.asarray(scope, dtype=np.int64)  # sorted robot indices
        self.utility = utility
        self.exact = len(self.scope) <= exact_scope
        self.evaluations = 0
        self._memo: dict[tuple[int, ...], float] = {}

    def _f(self, members: np.ndarray) -> float:
        """f_m(members); `evaluations` counts the calls (the factor's work), a memo keeps
        the values, since the prefixes of one round mostly recur in the next."""
        self.evaluations += 1
        if not len(members):
            return 0.0
        key = tuple(sorted(members.tolist()))
        v = self._memo.get(key)
        if v is None:
            v = self._memo[key] = float(self.utility.value(np.array(key, dtype=np.int64)))
        return v

    def messages(self, delta: np.ndarray) -> np.ndarray:
        """r_i for every robot of the scope, given each one's delta (same order)."""
        return self._exact(delta) if self.exact else self._prefixes(delta)

    # ------------------------------------------------------------ exact, s <= exact_scope
    @cached_property
    def _bits(self) -> np.ndarray:
        s = len(self.scope)
        masks = np.arange(1 << s)
        return ((masks[:, None] >> np.arange(s)) & 1).astype(bool)  # (2^s, s)

    @cached_property
    def _values(self) -> np.ndarray:
        return np.array([self._f(self.scope[row]) for row in self._bits])

    def _exact(self, delta: np.ndarray) -> np.ndarray:
        bits = self._bits
        total = self._values + nm.matvec(bits, delta)  # f(A) + delta(A) for every coalition A
        with_i = np.where(bits, total[:, None], -np.inf).max(axis=0) - delta
        without_i = np.where(bits, -np.inf, total[:, None]).max(axis=0)
        return with_i - without_i

    # ------------------------------------------------------------ greedy prefixes
    @cached_property
    def _singles(self) -> np.ndarray:
        return np.array([self._f(self.scope[k:k + 1]) for k in range(len(self.scope))])

    def _prefixes(self, delta: np.ndarray) -> np.ndarray:
        """Prefixes G_k of the scope sorted by f({j}) + delta_j (descending, ties by index),
        V_k = f(G_k) + delta(G_k), and 4 more evaluations per robot: s + 1 + 4 s in all."""
        s = len(self.scope)
        order = np.lexsort((self.scope, -(self._singles + delta)))
        g, d = self.scope[order], delta[order]
        cs = np.concatenate(([0.0], np.cumsum(d)))
        v = np.array([self._f(g[:k]) for k in range(s + 1)]) + cs
        best_before = np.maximum.accumulate(v)  # max over V_0..V_p
        arg_before = _running_argmax(v)
        best_after = np.maximum.accumulate(v[::-1])[::-1]  # max over V_p..V_s
        arg_after = _running_argmax(v[::-1])[::-1]
        arg_after = s - arg_after
        out = np.empty(s)
        for p in range(s):
            # with i: a prefix holding it, or the best one without it plus i (or with i in
            # place of its last robot)
            k = int(arg_before[p])
            joined = [best_after[p + 1] - d[p]]
            joined.extend(self._f(np.append(g[:j], g[p])) + cs[j] for j in (k, k - 1) if j >= 0)
            # without i: a prefix before it, or the best one holding it minus i (or with the
            # next robot in i's place)
            k = int(arg_after[p + 1])
            apart = [best_before[p]]
            apart.extend(self._f(np.delete(g[:j], p)) + cs[j] - d[p]
                         for j in (k, k + 1) if j <= s)
            out[order[p]] = max(joined) - max(apart)
        return out


def _running_argmax(v: np.ndarray) -> np.ndarray:
    """Index of the first maximum of v[:k + 1], for every k."""
    out = np.empty(len(v), dtype=np.int64)
    best = 0
    for k in range(len(v)):
        if v[k] > v[best]:
            best = k
        out[k] = best
    return out
