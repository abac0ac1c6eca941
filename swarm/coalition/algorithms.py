"""Every coalition algorithm behind one call, by the names the CLI accepts.

Baselines: docs/baselines.md; KS-COAL: docs/ks_coal.md.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from swarm.coalition.exact import solve_exact
from swarm.coalition.fast_max_sum import run_fast_max_sum
from swarm.coalition.greedy_ne import run_greedy_ne
from swarm.coalition.result import SolveResult
from swarm.coalition.runner import FMS_DAMPING, chain_budgets, nac_start, rl_plan, run_ks_coal
from swarm.errors import SwarmError
from swarm.model.problem import CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.transport.memory import MemoryNetwork

KS_FAMILY = ("ks", "ks1", "ks2", "ks3", "ks4", "random_k")
# NAC (docs/nac.md): KS-COAL with the network's k_i and nu_0; NACK its k_i from the previous
# solution; NACInit its nu_0 with random k_i; HGAN the network's nu_0 as it is, no KS-COAL
NAC_FAMILY = ("nac", "nack", "nacinit", "hgan")
# RL (docs/rl.md): each robot's task from the shared policy on its own observation
LEARNED = NAC_FAMILY + ("rl",)  # the paper's learned methods (section V.B)
AGENT_ALGOS = KS_FAMILY + LEARNED + ("greedy_ne", "fast_max_sum")  # agent processes
ALGORITHMS = ("ks", "ks1", "ks2", "ks3", "ks4", "random_k", "greedy_ne", "fast_max_sum",
              "exact", "idle") + LEARNED


def solve(problem: CoalitionProblem, algo: str, *, k: int | None = None, rounds: int = 200,
          seed: int = 0, initial: np.ndarray | None = None, team: TeamUtility | None = None,
          network: MemoryNetwork | None = None, refresh: int = 0, budget: int = 0,
          model: str | Path | None = None, policy: str | Path | None = None) -> SolveResult:
    """Run `algo` on `problem`; the one entry point of the CLI, sim and benches.

    `k`, `refresh` and `budget` (chains extended per robot and round, 0: all) concern the KS
    family only; `seed` draws Random-K's budgets and
    FastMaxSum's tie-breaking preferences; max-sum ignores `initial`. `model` is the NAC
    family's network file (default: the shipped one); RL's policy file is `policy`, else
    $SWARM_RL_POLICY, else the shipped one.
    """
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
    if algo == "rl":
        return _rl(problem, team, policy)
    if algo in NAC_FAMILY:
        return _nac(problem, algo, k, rounds, seed, initial, team, network, refresh, budget,
                    model)
    ks = chain_budgets(problem, algo, k, seed)
    return run_ks_coal(problem, ks, rounds, initial, network, team, refresh, algo=algo,
                       budget=budget)


def _nac(problem: CoalitionProblem, algo: str, k: int | None, rounds: int, seed: int,
         initial: np.ndarray | None, team: TeamUtility, network: MemoryNetwork | None,
         refresh: int, budget: int, model: str | Path | None) -> SolveResult:
    """The NAC family: the network's plan (k_i, nu_0), then KS-COAL from it (HGAN: none).
    The JSON adds `k` (robot id -> k_i used; HGAN: the network's) and `initial` (robot id
    -> task of the start)."""
    ks, start, k_net, nu0, think = nac_start(problem, algo, k, seed, team, model, initial)
    if algo == "hgan":
        res = SolveResult("hgan", nu0, team.rho(nu0), 0, 0, 0, True, True, think)
        ks, start = k_net, nu0
    else:
        res = run_ks_coal(problem, ks, rounds, start, network, team, refresh, algo=algo,
                          budget=budget)
        res.wall_s += think
    ids = [r.id for r in problem.robots]
    res.extra["k"] = {str(i): int(v) for i, v in zip(ids, ks)}
    res.extra["initial"] = {str(i): int(t) for i, t in problem.assignment_to_ids(start).items()}
    res.extra["inference_s"] = think
    return res


def _rl(problem: CoalitionProblem, team: TeamUtility, policy: str | Path | None) -> SolveResult:
    """The RL baseline: each robot's task chosen by the shared policy from its own
    observation; no exchange, no rounds (like HGAN, it needs no message). The JSON adds
    `inference_s`."""
    assign, think = rl_plan(problem, team, policy)
    res = SolveResult("rl", assign, team.rho(assign), 0, 0, 0, True, True, think)
    res.extra["inference_s"] = think
    return res
