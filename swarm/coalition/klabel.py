"""NAC's K label: the chain budget k* a robot needed in a solve of a trigger's problem.

Today's definition (paper section III.C, "a random choice of K"): the problem is solved
by KS-COAL with Random-K's budgets (`random_k`, seeded by the trigger), and a robot's k*
is the number J* of its switches that were part of an improvement of the best during that
solve, quantised to {1, 2, 3} (0 or 1 -> 1, 2 -> 2, 3 or more -> 3). The training data
(`swarm.learn.data`) and the oracle of `swarm bench accel` take it from here, so both
always use the same definition.
"""
from __future__ import annotations

import numpy as np

from swarm.coalition.algorithms import solve
from swarm.coalition.result import SolveResult
from swarm.model.problem import CoalitionProblem
from swarm.model.team import TeamUtility

K_LEVELS = (1, 2, 3)
LABEL_ALGO = "random_k"  # the labelling solver


def quantise_k(raising: np.ndarray) -> np.ndarray:
    """J* -> k* in {1, 2, 3}."""
    return np.clip(np.asarray(raising, dtype=np.int64), K_LEVELS[0], K_LEVELS[-1])


def k_label(problem: CoalitionProblem, team: TeamUtility, *, seed: int, rounds: int,
            budget: int) -> tuple[np.ndarray, SolveResult]:
    """(k* per robot, the labelling solve) of `problem` from its initial assignment."""
    out = solve(problem, LABEL_ALGO, rounds=rounds, seed=seed, team=team, budget=budget)
    return quantise_k(np.asarray(out.extra["raising_switches"])), out


__all__ = ["K_LEVELS", "LABEL_ALGO", "k_label", "quantise_k"]
