"""GreedyNE in-process: every robot stepped round by round over the in-memory radio."""
from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from swarm.coalition.greedy_ne.plan import ArbiterPlan
from swarm.coalition.greedy_ne.records import (
    MAX_OPEN,
)
from swarm.coalition.greedy_ne.robot import GreedyNeRobot
from swarm.coalition.result import SolveResult
from swarm.coalition.rounds import exchange_round, island_facts
from swarm.coalition.routing import Topology
from swarm.model.problem import IDLE, CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.transport.memory import MemoryNetwork

Observer = Callable[[int, list[GreedyNeRobot]], None]


def run_greedy_ne(problem: CoalitionProblem, rounds: int = 200,
                  initial: np.ndarray | None = None, network: MemoryNetwork | None = None,
                  team: TeamUtility | None = None, observer: Observer | None = None,
                  mode: str = "cluster", max_open: int = MAX_OPEN,
                  disjoint: bool = False) -> SolveResult:
    """Run distributed GreedyNE for at most `rounds` rounds; stop early once converged.

    Converged: a round in which nobody sent anything, nothing is in flight and no robot has
    a request, a switch or an arbiter's decision outstanding. Then every robot's view is
    exact on its tasks and it found no rise there: the executed assignment is Nash-stable
    (1-serial stable) in each radio component. `mode`: the arbiters' placement (`ArbiterPlan`);
    `disjoint`: the switches of one round touch disjoint tasks (`Arbiter`); `max_open`: see
    `Arbiter`. `observer(round, robots)` is called after every round (tests, traces).
    """
    team = team or TeamUtility(problem)
    net = network if network is not None else MemoryNetwork(problem.neighbours)
    init = problem.initial if initial is None else np.asarray(initial, dtype=np.int64)
    plan = ArbiterPlan(problem, Topology(problem.neighbours), mode)
    robots = [GreedyNeRobot(i, problem, team, init, plan, max_open, disjoint)
              for i in range(problem.n_robots)]
    start = time.perf_counter()
    history: list[dict[str, float]] = []
    converged = False
    done = 0
    for r in range(1, rounds + 1):
        sent = exchange_round(robots, net, lambda pkt: pkt.size)
        done = r
        u = team.rho(executed(robots))
        history.append({"round": r, "wall_s": time.perf_counter() - start, "best": u,
                        "utility": u, "messages": net.counters.messages,
                        "packets": net.counters.packets})
        if observer is not None:
            observer(r, robots)
        if not sent and net.in_flight() == 0 and not any(rb.busy for rb in robots):
            converged = True
            break
    assign = executed(robots)
    arbiters = [rb.arbiter for rb in robots if rb.arbiter is not None]
    return SolveResult("greedy_ne", assign, team.rho(assign), net.counters.messages,
                       net.counters.packets, done, converged, _views_right(problem, robots, assign),
                       time.perf_counter() - start, history,
                       {"mode": mode, "switches": sum(rb.switches for rb in robots),
                        "arbiters": len(arbiters),
                        "max_reach": max(plan.reach.values(), default=0),
                        "decisions": sum(a.decisions for a in arbiters),
                        **island_facts(problem, init, assign, team)})


def _views_right(problem: CoalitionProblem, robots: list[GreedyNeRobot],
                 assign: np.ndarray) -> bool:
    """Every robot's copy is right about the coalitions of the tasks it can join, within its
    component: all it hears about, and all its best response reads."""
    comps = problem.components
    for rb in robots:
        mine = comps == comps[rb.i]
        for m in rb.options:
            if m != IDLE and not np.array_equal(mine & (rb.view == m), mine & (assign == m)):
                return False
    return True


def executed(robots: list[GreedyNeRobot]) -> np.ndarray:
    """What the team does: each robot's own task."""
    return np.array([rb.own_task for rb in robots], dtype=np.int64)
