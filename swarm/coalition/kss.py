"""Independent K-serial-stability checker (paper Def. 5) by enumerating rooted chains.

Deliberately shares no code with KS-COAL's search: it applies switches to a full copy of
the assignment and recomputes rho from scratch. States that are *identical* -- same
assignment, same last robot, same switches left -- are expanded once, which is exact.
Exponential in k: meant for small problems and small k.
"""
from __future__ import annotations

import numpy as np

from swarm.model.problem import CoalitionProblem
from swarm.model.team import TeamUtility

EPS = 1e-9
Switch = tuple[int, int]  # (robot index, task index or IDLE)


def improving_chain(problem: CoalitionProblem, assign: np.ndarray, ks: np.ndarray,
                    team: TeamUtility | None = None, eps: float = EPS) -> list[Switch] | None:
    """A rooted chain of length <= k_root raising rho by more than eps, or None if KSS."""
    team = team or TeamUtility(problem)
    base = np.asarray(assign, dtype=np.int64)
    rho0 = team.rho(base)
    for root in range(problem.n_robots):
        found = _search_root(problem, team, base, rho0, root, int(ks[root]), eps)
        if found is not None:
            return found
    return None


def is_kss(problem: CoalitionProblem, assign: np.ndarray, ks: np.ndarray,
           team: TeamUtility | None = None) -> bool:
    return improving_chain(problem, assign, ks, team) is None


def _search_root(problem: CoalitionProblem, team: TeamUtility, base: np.ndarray, rho0: float,
                 root: int, k: int, eps: float) -> list[Switch] | None:
    visited: set[tuple[bytes, int, int]] = set()
    # stack of (assignment after the chain, chain so far); the last switch's robot is the tail
    stack: list[tuple[np.ndarray, list[Switch]]] = []
    for m in problem.options(root):
        a = base.copy()
        a[root] = m
        stack.append((a, [(root, m)]))
    while stack:
        a, chain = stack.pop()
        last = chain[-1][0]
        state = (a.tobytes(), last, k - len(chain))
        if state in visited:
            continue
        visited.add(state)
        if team.rho(a) > rho0 + eps:
            return chain
        if len(chain) >= k:
            continue
        for j in problem.neighbours[last]:
            for m in problem.options(j):
                b = a.copy()
                b[j] = m
                stack.append((b, chain + [(j, m)]))
    return None
