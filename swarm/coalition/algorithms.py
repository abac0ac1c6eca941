"""The built-in coalition algorithms, one registry entry each, and `solve`, the one call
that runs any registered algorithm in-process (swarm.coalition.registry). The NAC family
and RL register themselves (`swarm.nac.algorithms`, `swarm.rl.algorithm`).

Baselines: docs/baselines.md; KS-COAL: docs/ks_coal.md; NAC: docs/nac.md; RL: docs/rl.md.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from swarm.coalition import fast_max_sum as fms
from swarm.coalition import greedy_ne as gne
from swarm.coalition.exact import solve_exact
from swarm.coalition.ks_coal import KS_WIRE
from swarm.coalition.registry import Algorithm, Options, entries, register
from swarm.coalition.result import SolveResult
from swarm.coalition.runner import (
    FMS_DAMPING,
    RANDOM_K,
    ChainBudgets,
    ks_family_robot,
    run_ks_coal,
)
from swarm.errors import SwarmError
from swarm.model.problem import CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.transport.memory import MemoryNetwork

# ------------------------------------------------------------------ in-process solves

def _ks_solve(algo: str, budgets: ChainBudgets):  # type: ignore[no-untyped-def]
    def run(problem: CoalitionProblem, team: TeamUtility, o: Options) -> SolveResult:
        ks = budgets.of(problem, o.k, o.seed)
        return run_ks_coal(problem, ks, o.rounds, o.initial, o.network, team, o.refresh,
                           algo=algo, budget=o.budget)
    return run


def _idle_solve(problem: CoalitionProblem, team: TeamUtility, o: Options) -> SolveResult:
    assign = np.full(problem.n_robots, -1, dtype=np.int64)
    return SolveResult("idle", assign, team.rho(assign), 0, 0, 0, True, True, 0.0)


def _exact_solve(problem: CoalitionProblem, team: TeamUtility, o: Options) -> SolveResult:
    t0 = time.perf_counter()
    assign, u = solve_exact(problem, team)
    return SolveResult("exact", assign, u, 0, 0, 0, True, True, time.perf_counter() - t0)


def _gne_solve(problem: CoalitionProblem, team: TeamUtility, o: Options) -> SolveResult:
    return gne.run_greedy_ne(problem, o.rounds, o.initial, o.network, team)


def _gne_robot(problem: CoalitionProblem, index: int, team: TeamUtility,
               o: Options) -> gne.GreedyNeRobot:
    return gne.gne_robot(problem, index, team)


def _fms_solve(problem: CoalitionProblem, team: TeamUtility, o: Options) -> SolveResult:
    return fms.run_fast_max_sum(problem, o.rounds, o.seed, o.network, team, damping=FMS_DAMPING)


def _fms_robot(problem: CoalitionProblem, index: int, team: TeamUtility,
               o: Options) -> fms.FmsRobot:
    return fms.fms_robot(problem, index, o.seed, FMS_DAMPING)


# ------------------------------------------------------------------ the entries

# (name, help, chain budgets, in the benches' default set)
_KS = (("ks", "KS-COAL with the problem file's k_i (default 2; --k sets every robot's)",
        ChainBudgets(), False),
       ("ks1", "KS-COAL, k = 1 for every robot (Nash stability)", ChainBudgets(1), False),
       ("ks2", "KS-COAL, k = 2 for every robot", ChainBudgets(2), True),
       ("ks3", "KS-COAL, k = 3 for every robot", ChainBudgets(3), True),
       ("ks4", "KS-COAL, k = 4 for every robot", ChainBudgets(4), True),
       ("random_k", "KS-COAL with each robot's k drawn from 1..4 (--seed)", RANDOM_K, True))
for _name, _help, _budgets, _benched in _KS:
    register(Algorithm(name=_name, help=_help, solve=_ks_solve(_name, _budgets),
                       robot=ks_family_robot(_budgets), wire=KS_WIRE, family="ks",
                       takes_k=_budgets.takes_k, fixed_k=_budgets.fixed, benched=_benched,
                       quiet_when_idle=True))
register(Algorithm(name="greedy_ne", help="distributed GreedyNE, arbitrated best responses "
                   "to a Nash-stable assignment (baseline)", solve=_gne_solve,
                   robot=_gne_robot, wire=gne.GNE_WIRE, family="baseline", benched=True))
register(Algorithm(name="fast_max_sum", help="FastMaxSum, max-sum message passing on the "
                   "task-robot factor graph (baseline)", solve=_fms_solve, robot=_fms_robot,
                   wire=fms.FMS_WIRE, family="baseline", benched=True))
register(Algorithm(name="exact", help="the optimum by exhaustive search (small problems, "
                   "in-process only)", solve=_exact_solve, family="floor"))
register(Algorithm(name="idle", help="every robot idle, nothing said (the floor)",
                   solve=_idle_solve, family="floor", benched=True))


def names(*, agents: bool = False, family: str | None = None,
          learned: bool | None = None, benched: bool | None = None) -> tuple[str, ...]:
    """Registered algorithms (plugins included), in registration order: those an agent
    process can run (`agents`), of one family, learned or not, in the benches' default set
    or not."""
    return tuple(n for n, a in entries().items()
                 if (not agents or not a.in_process_only)
                 and (family is None or a.family == family)
                 and (learned is None or a.learned == learned)
                 and (benched is None or a.benched == benched))


def algorithm(name: str) -> Algorithm:
    """The entry of `name`; SwarmError, in one line, if there is none."""
    found = entries().get(name)
    if found is None:
        raise SwarmError(f"unknown algorithm {name!r} (known: {', '.join(names())})")
    return found


def algorithm_help() -> str:
    """One line per algorithm, for a CLI's --help."""
    return "; ".join(f"{n}: {a.help}" for n, a in entries().items())


DEFAULT = "ks2"  # the default of swarm sim, up, lab and solve: the guaranteed one


def solve(problem: CoalitionProblem, algo: str, *, k: int | None = None, rounds: int = 200,
          seed: int = 0, initial: np.ndarray | None = None, team: TeamUtility | None = None,
          network: MemoryNetwork | None = None, refresh: int = 0, budget: int = 0,
          model: str | Path | None = None, policy: str | Path | None = None) -> SolveResult:
    """Run `algo` on `problem` in-process; the one entry point of the CLI, sim and benches.

    `k`, `refresh` and `budget` (chains extended per robot and round, 0: all) concern the KS
    and NAC families only; `seed` draws Random-K's budgets and FastMaxSum's tie-breaking
    preferences; max-sum ignores `initial`. `model` is the NAC family's network file
    (default: the shipped one); RL's policy file is `policy`, else $SWARM_RL_POLICY, else
    the shipped one.
    """
    entry = algorithm(algo)
    entry.check_k(k)
    opts = Options(k=k, rounds=rounds, seed=seed, initial=initial, network=network,
                   refresh=refresh, budget=budget, model=model, policy=policy)
    return entry.solve(problem, team or TeamUtility(problem), opts)
