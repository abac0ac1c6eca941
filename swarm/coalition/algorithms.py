"""Every coalition algorithm behind one call, by the names the CLI accepts.

Baselines: docs/baselines.md; KS-COAL: docs/ks_coal.md.
"""
from __future__ import annotations

import time

import numpy as np

from swarm.coalition.exact import solve_exact
from swarm.coalition.fast_max_sum import run_fast_max_sum
from swarm.coalition.greedy_ne import run_greedy_ne
from swarm.coalition.result import SolveResult
from swarm.coalition.runner import chain_budgets, run_ks_coal
from swarm.errors import SwarmError
from swarm.model.problem import CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.transport.memory import MemoryNetwork

KS_FAMILY = ("ks", "ks1", "ks2", "ks3", "ks4", "random_k")  # what agent processes run (`swarm up`)
ALGORITHMS = ("ks", "ks1", "ks2", "ks3", "ks4", "random_k", "greedy_ne", "fast_max_sum",
              "exact", "idle")
# max-sum's message damping as `solve` runs it: its best of 0, 0.5, 0.9 (docs/baselines.md)
FMS_DAMPING = 0.5
# the learned methods of the paper (section V.B); not in ALGORITHMS, so the CLI rejects them
LEARNED = ("nac", "nack", "nacinit", "hgan", "rl")


def solve(problem: CoalitionProblem, algo: str, *, k: int | None = None, rounds: int = 200,
          seed: int = 0, initial: np.ndarray | None = None, team: TeamUtility | None = None,
          network: MemoryNetwork | None = None, refresh: int = 0, budget: int = 0) -> SolveResult:
    """Run `algo` on `problem`; the one entry point of the CLI, sim and benches.

    `k`, `refresh` and `budget` (chains extended per robot and round, 0: all) concern the KS
    family only; `seed` draws Random-K's budgets and
    FastMaxSum's tie-breaking preferences; max-sum ignores `initial`.
    """
    if algo in LEARNED:
        raise SwarmError(f"algorithm {algo!r} is not implemented yet: needs the NAC issue")
    if algo not in ALGORITHMS:
        raise SwarmError(f"unknown algorithm {algo!r} (known: {', '.join(ALGORITHMS)})")
    if k is not None and k < 1:
        raise SwarmError(f"--k must be >= 1, got {k}")
    team = team or TeamUtility(problem)
    if algo == "idle":  # the floor: every robot idle, nothing said
        assign = np.full(problem.n_robots, -1, dtype=np.int64)
        return SolveResult("idle", assign, team.rho(assign), 0, 0, 0, True, True, 0.0)
    if algo == "exact":
        t0 = time.perf_counter()
        assign, u = solve_exact(problem, team)
        return SolveResult("exact", assign, u, 0, 0, 0, True, True, time.perf_counter() - t0)
    if algo == "greedy_ne":
        return run_greedy_ne(problem, rounds, initial, network, team)
    if algo == "fast_max_sum":
        return run_fast_max_sum(problem, rounds, seed, network, team, damping=FMS_DAMPING)
    ks = chain_budgets(problem, algo, k, seed)
    return run_ks_coal(problem, ks, rounds, initial, network, team, refresh, algo=algo,
                       budget=budget)
