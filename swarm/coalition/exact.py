"""Exact (exhaustive) solver for small coalition problems."""
from __future__ import annotations

import itertools
import math

import numpy as np

from swarm.errors import SwarmError
from swarm.model.problem import CoalitionProblem
from swarm.model.team import TeamUtility

MAX_ASSIGNMENTS = 200_000  # prod_i (|Omega_i| + 1) above this is refused


def search_size(problem: CoalitionProblem) -> int:
    return math.prod(len(problem.options(i)) for i in range(problem.n_robots))


def solve_exact(problem: CoalitionProblem, team: TeamUtility | None = None,
                limit: int = MAX_ASSIGNMENTS) -> tuple[np.ndarray, float]:
    """The assignment of maximum rho (first found on ties) and its utility."""
    size = search_size(problem)
    if size > limit:
        raise SwarmError(f"exact solver refuses this problem: {size:,} assignments to enumerate "
                         f"(limit {limit:,}); use a KS-COAL algorithm (ks, ks2, ...)")
    team = team or TeamUtility(problem)
    best = problem.initial.copy()
    best_u = team.rho(best)
    for combo in itertools.product(*(problem.options(i) for i in range(problem.n_robots))):
        a = np.fromiter(combo, dtype=np.int64, count=problem.n_robots)
        u = team.rho(a)
        if u > best_u + 1e-12:
            best, best_u = a, u
    return best, best_u
