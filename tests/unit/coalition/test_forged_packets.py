"""Forged but well-formed KS-COAL packets from a neighbour (false gains and utilities,
impossible or out-of-range switches, bests that are invalid or not better, keys of
nothing) never lower an honest robot's best: every best a robot holds is a valid
assignment whose utility it computed itself, and it only ever rises. Once the forger falls
silent the honest robots still settle."""
from __future__ import annotations

from typing import Any

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from swarm.coalition.ks_coal import KsCoalRobot, KsPacket, message_count
from swarm.coalition.ks_consensus import claim_agrees
from swarm.model.problem import CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.transport.memory import MemoryNetwork
from tests.unit.coalition.problems import problems

SETTINGS = settings(max_examples=80, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@st.composite
def forged(draw: Any, problem: CoalitionProblem, honest: list[KsCoalRobot]) -> KsPacket:
    """A packet a lying neighbour could send: a key that is someone's (or nobody's), a
    claimed utility far above the truth, a best of any shape, chains of any switches."""
    n, m = problem.n_robots, problem.n_tasks
    key = draw(st.one_of(st.sampled_from([rb.key for rb in honest]),
                         st.integers(0, 2**63 - 1)))
    utility = draw(st.floats(-1e6, 1e6, allow_nan=False))
    task = st.integers(-2, m + 1)  # -1 is idle; the rest in range or not
    best = draw(st.one_of(st.none(), st.lists(task, min_size=n, max_size=n).map(tuple),
                          st.lists(task, max_size=n + 2).map(tuple)))
    switch = st.tuples(st.integers(-1, n + 1), task)
    chains = draw(st.lists(st.tuples(st.lists(switch, max_size=4).map(tuple),
                                     st.integers(-1, 4), st.floats(-1e3, 1e3, allow_nan=False)),
                           max_size=6))
    return KsPacket(key, utility, best, tuple(chains))


@SETTINGS
@given(problems(max_robots=5, max_tasks=3), st.data())
def test_forged_packets_never_lower_an_honest_robots_best(problem, data):
    team = TeamUtility(problem)
    ks = problem.chain_budgets(2)
    robots = [KsCoalRobot(i, problem, team, int(ks[i]), problem.initial)
              for i in range(problem.n_robots)]
    forger = 0
    honest = [rb for rb in robots if rb.i != forger]
    net = MemoryNetwork(problem.neighbours)
    floor = {rb.i: rb.best_u for rb in honest}
    forging = data.draw(st.integers(1, 12))
    for rnd in range(forging + 200):
        for rb, radio in zip(robots, net.radios()):
            inbox = radio.receive()
            if rb.i == forger:
                if rnd < forging:
                    for _ in range(data.draw(st.integers(1, 3))):
                        pkt = data.draw(forged(problem, honest))
                        radio.broadcast(pkt, message_count(pkt))
                continue
            pkt = rb.step(inbox)
            if pkt is not None:
                radio.broadcast(pkt, message_count(pkt))
            assert problem.is_valid(rb.best)
            # its own figure, or a claim that agrees with it (the last bits of another
            # processor's arithmetic): never a forged one
            assert claim_agrees(team.rho(rb.best), rb.best_u)
            assert rb.best_u >= floor[rb.i]  # a best only ever rises
            floor[rb.i] = rb.best_u
        net.advance()
        if rnd >= forging and all(rb.idle for rb in honest) and net.in_flight() == 0:
            break
    else:
        raise AssertionError("the honest robots did not settle after the forger fell silent")
    start = team.rho(problem.initial)
    assert all(rb.best_u >= start - 1e-12 for rb in honest)
    assert np.isfinite([rb.best_u for rb in honest]).all()
