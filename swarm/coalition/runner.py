"""Drives the KS-COAL robots round by round over the in-memory network.

The same robots run in-process here (benches, tests, `swarm solve`, `swarm sim`) and one
per process over Zenoh (agent/); only the radio differs. `ks_family_robot` builds one robot
as this driver does, for an agent process; `swarm.coalition.algorithms` registers it, and
the NAC family (`swarm.nac.algorithms`) and RL (`swarm.rl.algorithm`) register their own.
"""
from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from swarm.coalition.chains import BaseCache, assignment_key
from swarm.coalition.ks_coal import KsCoalRobot, message_count
from swarm.coalition.registry import Options
from swarm.coalition.result import SolveResult
from swarm.coalition.rounds import (
    exchange_round,
    island_facts,
    island_groups,
    islands_agree,
    settled,
)
from swarm.errors import SwarmError
from swarm.model.problem import CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.transport.base import Envelope
from swarm.transport.memory import MemoryNetwork

DEFAULT_K = 2
# max-sum's message damping as `solve` runs it: its best of 0, 0.5, 0.9 (docs/baselines.md)
FMS_DAMPING = 0.5


@dataclass(frozen=True)
class ChainBudgets:
    """How a run of the KS family gives each robot its k_i: `fixed` for every robot
    (KS1-KS4), `drawn` from 1..4 by the seed (Random-K), or else the problem file's k_i
    (default `DEFAULT_K`), which `--k` overrides."""

    fixed: int | None = None
    drawn: bool = False

    @property
    def takes_k(self) -> bool:
        """Whether `--k` means something here."""
        return self.fixed is None and not self.drawn

    def of(self, problem: CoalitionProblem, k: int | None, seed: int) -> np.ndarray:
        n = problem.n_robots
        if self.fixed is not None:
            return np.full(n, self.fixed, dtype=np.int64)
        if self.drawn:
            return np.random.default_rng(seed).integers(1, 5, size=n)
        if k is not None:
            return np.full(n, k, dtype=np.int64)
        return problem.chain_budgets(DEFAULT_K)


RANDOM_K = ChainBudgets(drawn=True)


def run_ks_coal(problem: CoalitionProblem, ks: np.ndarray, rounds: int = 200,
                initial: np.ndarray | None = None, network: MemoryNetwork | None = None,
                team: TeamUtility | None = None, refresh: int = 0, patience: int | None = None,
                algo: str = "ks", budget: int = 0, k_start: int | None = None) -> SolveResult:
    """Run KS-COAL for at most `rounds` rounds; stop early once converged.

    Converged (no faults): every robot holds the same best and nothing is left to send,
    so every chain rooted on that best has been extended to its budget (docs/ks_coal.md).
    With `refresh` > 0 robots keep re-sending; then converged means every robot has held
    the same best for `patience` rounds (default refresh + max k + 1: one full re-sent epoch).
    """
    team = team or TeamUtility(problem)
    net = network if network is not None else MemoryNetwork(problem.neighbours)
    init = problem.initial if initial is None else np.asarray(initial, dtype=np.int64)
    if not problem.is_valid(init):
        raise SwarmError("initial assignment puts a robot on a task outside its capable set")
    bases = BaseCache(team)
    robots = [KsCoalRobot(i, problem, team, int(ks[i]), init, refresh, bases, budget,
                          None if k_start is None else min(k_start, int(ks[i])))
              for i in range(problem.n_robots)]
    if patience is None:
        patience = refresh + int(max(ks, default=1)) + 1
    start = time.perf_counter()
    history: list[dict[str, float]] = []
    converged = False
    done = 0
    for r in range(1, rounds + 1):
        exchange_round(robots, net, message_count)
        done = r
        history.append(_snapshot(r, start, robots, team, net))
        if refresh:
            converged = _islands_agree(problem, robots) and all(
                r - rb.changed_round >= patience and rb.caught_up for rb in robots)
        else:
            converged = settled(problem, {i: rb.key for i, rb in enumerate(robots)},
                                all(rb.idle for rb in robots), net.in_flight())
        if converged:
            break
    res = _result(algo, problem, robots, team, net, done, converged,
                  time.perf_counter() - start, history)
    res.extra.update(island_facts(problem, init, res.assignment, team, [
        converged or (all(robots[i].idle for i in group) and net.in_flight_to(group) == 0
                      and len({robots[i].key for i in group}) == 1)
        for group in island_groups(problem)]))
    return res


class PlanRobot:
    """A robot that executes a plan it computed alone, with no exchange: HGAN's, the
    network's nu_0 (every robot that holds the problem computes the same), or RL's. It answers
    rounds as a `KsCoalRobot` does, sends nothing and is idle from the start, so a lockstep
    clock settles after one round and a realtime agent runs its rounds empty."""

    def __init__(self, index: int, assign: np.ndarray) -> None:
        self.i = index
        self.best = np.asarray(assign, dtype=np.int64)
        self.key = assignment_key(self.best)
        self.round = 0
        self.idle = True

    @property
    def own_task(self) -> int:
        return int(self.best[self.i])

    def step(self, inbox: list[Envelope]) -> None:
        self.round += 1


def ks_family_robot(budgets: ChainBudgets) -> Callable[
        [CoalitionProblem, int, TeamUtility, Options], KsCoalRobot]:
    """The robot factory of a KS-family algorithm: robot `index` with its k_i (`budgets`)
    from the problem's start, as `run_ks_coal` builds it."""
    def build(problem: CoalitionProblem, index: int, team: TeamUtility,
              o: Options) -> KsCoalRobot:
        ks = budgets.of(problem, o.k, o.seed)
        return KsCoalRobot(index, problem, team, int(ks[index]), problem.initial, 0,
                           BaseCache(team), o.budget)
    return build


def _islands_agree(problem: CoalitionProblem, robots: list[KsCoalRobot]) -> bool:
    """Every robot holds the same best as the rest of its communication component."""
    return islands_agree(problem, {i: rb.key for i, rb in enumerate(robots)})


def executed(robots: list[KsCoalRobot]) -> np.ndarray:
    """What the team does: each robot takes its own task from its own best."""
    return np.array([rb.own_task for rb in robots], dtype=np.int64)


def _snapshot(r: int, start: float, robots: list[KsCoalRobot], team: TeamUtility,
              net: MemoryNetwork) -> dict[str, float]:
    return {"round": r, "wall_s": time.perf_counter() - start,
            "best": max(rb.best_u for rb in robots) if robots else 0.0,
            "utility": team.rho(executed(robots)),
            "messages": net.counters.messages, "packets": net.counters.packets}


def _result(algo: str, problem: CoalitionProblem, robots: list[KsCoalRobot], team: TeamUtility,
            net: MemoryNetwork, rounds: int, converged: bool, wall: float,
            history: list[dict[str, float]]) -> SolveResult:
    assign = executed(robots)
    raised = np.zeros(problem.n_robots, dtype=np.int64)
    left = np.full(problem.n_robots, -1, dtype=np.int64)
    for rb in robots:
        for r, n in rb.raised.items():
            raised[r] += n
        for r, n in rb.raised_left.items():
            left[r] = n if left[r] < 0 else min(left[r], n)
    extra = {"stale_chains": sum(rb.stale for rb in robots),
             # per robot, its switches that were part of an improvement of the best (J*)
             "raising_switches": raised.tolist(),
             # per robot, the fewest switches left on an improvement it was part of (-1: none)
             "raising_left": left.tolist(),
             "rejected": sum(rb.rejected for rb in robots),
             "dropped_packets": net.counters.dropped,
             # the chain budgets (a growing budget's full k)
             "k": [rb.k_max for rb in robots] if len({rb.k_max for rb in robots}) > 1 else
             (robots[0].k_max if robots else None)}
    return SolveResult(algo, assign, team.rho(assign), net.counters.messages,
                       net.counters.packets, rounds, converged,
                       _islands_agree(problem, robots), wall, history, extra)
