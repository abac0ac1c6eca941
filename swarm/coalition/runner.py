"""Drives per-robot coalition state machines round by round over a Network.

The same robots run in-process here (benches, tests, `swarm solve`, `swarm sim`) and one
per process over Zenoh; only the Network differs.
"""
from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from swarm.coalition.chains import BaseCache
from swarm.coalition.ks_coal import KsCoalRobot, message_count
from swarm.coalition.result import SolveResult
from swarm.errors import SwarmError
from swarm.model.problem import CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.transport.base import Network
from swarm.transport.memory import MemoryNetwork


def run_ks_coal(problem: CoalitionProblem, ks: np.ndarray, rounds: int = 200,
                initial: np.ndarray | None = None, network: Network | None = None,
                team: TeamUtility | None = None, refresh: int = 0, patience: int | None = None,
                algo: str = "ks", budget: int = 0) -> SolveResult:
    """Run KS-COAL for at most `rounds` rounds; stop early once converged.

    Converged (no faults): every robot holds the same best and nothing is left to send,
    so every chain rooted on that best has been extended to its budget (docs/ks_coal.md).
    With `refresh` > 0 robots keep re-sending; then converged means every robot has held
    the same best for `patience` rounds (default refresh + max k + 1: one full re-sent epoch).
    """
    team = team or TeamUtility(problem)
    net = network if network is not None else MemoryNetwork(problem.neighbors)
    init = problem.initial if initial is None else np.asarray(initial, dtype=np.int64)
    if not problem.is_valid(init):
        raise SwarmError("initial assignment puts a robot on a task outside its capable set")
    bases = BaseCache(team)
    robots = [KsCoalRobot(i, problem, team, int(ks[i]), init, refresh, bases, budget)
              for i in range(problem.n_robots)]
    if patience is None:
        patience = refresh + int(max(ks, default=1)) + 1
    start = time.perf_counter()
    history: list[dict[str, float]] = []
    converged = False
    done = 0
    for r in range(1, rounds + 1):
        exchange_round(robots, net, message_count)
        quiet = all(rb.idle for rb in robots)
        done = r
        history.append(_snapshot(r, start, robots, team, net))
        same = _agree(problem, robots)
        if refresh:
            # also every queue empty: work still waiting is work not yet done
            converged = same and all(r - rb.changed_round >= patience and not rb.queue
                                     for rb in robots)
        else:
            converged = same and quiet and net.in_flight() == 0
        if converged:
            break
    return _result(algo, problem, robots, team, net, done, converged,
                   time.perf_counter() - start, history)


def ks_robot(problem: CoalitionProblem, index: int, algo: str, k: int | None, seed: int,
             budget: int = 0, team: TeamUtility | None = None) -> KsCoalRobot:
    """Robot `index` of a KS-family run, built exactly as `solve` builds it in-process
    (same k_i, same start, same budget): what one agent process runs at a trigger."""
    from swarm.coalition.algorithms import chain_budgets  # algorithms imports this module

    team = team or TeamUtility(problem)
    ks = chain_budgets(problem, algo, k, seed)
    return KsCoalRobot(index, problem, team, int(ks[index]), problem.initial, 0,
                       BaseCache(team), budget)


def agree(problem: CoalitionProblem, keys: dict[int, int]) -> bool:
    """Robots (problem index -> key of its best) agree within each radio component."""
    seen: dict[int, int] = {}
    comps = problem.components
    for i, key in keys.items():
        if seen.setdefault(int(comps[i]), key) != key:
            return False
    return True


def _agree(problem: CoalitionProblem, robots: list[KsCoalRobot]) -> bool:
    """Every robot holds the same best as the rest of its communication component.

    Robots that no radio path connects cannot agree; each component reaches its own
    consensus (the paper assumes a connected graph; docs/ks_coal.md)."""
    return agree(problem, {i: rb.key for i, rb in enumerate(robots)})


def exchange_round(robots: Sequence[Any], net: Network, count: Callable[[Any], int]) -> bool:
    """One synchronous round: each robot reads its inbox, steps and broadcasts what it
    has to say (`count` gives the algorithm messages in a packet); True if anyone spoke."""
    sent = False
    for i, rb in enumerate(robots):
        pkt = rb.step(net.inbox(i))
        if pkt is not None:
            sent = True
            net.broadcast(i, pkt, count(pkt))
    net.advance()
    return sent


def executed(robots: list[KsCoalRobot]) -> np.ndarray:
    """What the team does: each robot takes its own task from its own best."""
    return np.array([rb.own_task for rb in robots], dtype=np.int64)


def _snapshot(r: int, start: float, robots: list[KsCoalRobot], team: TeamUtility,
              net: Network) -> dict[str, float]:
    return {"round": r, "wall_s": time.perf_counter() - start,
            "best": max(rb.best_u for rb in robots) if robots else 0.0,
            "utility": team.rho(executed(robots)),
            "messages": net.counters.messages, "packets": net.counters.packets}


def _result(algo: str, problem: CoalitionProblem, robots: list[KsCoalRobot], team: TeamUtility,
            net: Network, rounds: int, converged: bool, wall: float,
            history: list[dict[str, float]]) -> SolveResult:
    assign = executed(robots)
    extra = {"stale_chains": sum(rb.stale for rb in robots),
             "rejected": sum(rb.rejected for rb in robots),
             "dropped_packets": net.counters.dropped,
             "k": [rb.k for rb in robots] if len({rb.k for rb in robots}) > 1 else
             (robots[0].k if robots else None)}
    return SolveResult(algo, assign, team.rho(assign), net.counters.messages,
                       net.counters.packets, rounds, converged,
                       _agree(problem, robots), wall, history, extra)
