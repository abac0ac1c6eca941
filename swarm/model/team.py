"""The team utility rho(nu) = sum_m f_m(C_m) / M (paper eq. 2), with a coalition cache."""
from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from swarm.model.problem import IDLE, CoalitionProblem


def mask_of(members: Iterable[int]) -> int:
    """The bitmask (bit r set: robot r) of robot indices, as `TeamUtility.f_mask` reads it."""
    mask = 0
    for r in members:
        mask |= 1 << r
    return mask


class TeamUtility:
    """Evaluates f_m on coalitions (sorted tuples of robot indices), memoised per task.

    The cache is a pure memo of pure functions: sharing one TeamUtility between the robots
    of an in-process run changes speed, never results.
    """

    def __init__(self, problem: CoalitionProblem) -> None:
        self.problem = problem
        # rho's divisor: the number of tasks (1 for a problem with none)
        self.divisor = max(problem.n_tasks, 1)
        self._fs = [t.utility for t in problem.tasks]
        self._cache: dict[tuple[int, tuple[int, ...]], float] = {}
        self._mask_cache: dict[tuple[int, int], float] = {}
        self.evaluations = 0

    def f(self, m: int, members: tuple[int, ...]) -> float:
        """f_m(C) for a sorted tuple of robot indices."""
        key = (m, members)
        v = self._cache.get(key)
        if v is None:
            self.evaluations += 1
            v = float(self._fs[m].value(np.asarray(members, dtype=np.int64)))
            self._cache[key] = v
        return v

    def f_mask(self, m: int, members: int) -> float:
        """f_m(C) for a bitmask of robot indices (bit r: robot r), memoised apart: a hit
        hashes two ints, no sort and no set."""
        key = (m, members)
        v = self._mask_cache.get(key)
        if v is None:
            robots = []
            while members:
                low = members & -members
                robots.append(low.bit_length() - 1)
                members ^= low
            v = self._mask_cache[key] = self.f(m, tuple(robots))
        return v

    def coalitions(self, assign: np.ndarray) -> list[tuple[int, ...]]:
        groups: list[list[int]] = [[] for _ in range(self.problem.n_tasks)]
        for i, a in enumerate(assign.tolist()):
            if a != IDLE:
                groups[a].append(i)
        return [tuple(g) for g in groups]

    def rho(self, assign: np.ndarray) -> float:
        """Team utility: mean over tasks, summed in task order so every robot gets one float."""
        return float(sum(self.f(m, c) for m, c in enumerate(self.coalitions(assign)))) / self.divisor
