"""KS-COAL's chain search (swarm/coalition/ks_search.py): every gain it computes is the
exact change of rho, a chain's last switch keeps the best exact result, derived evaluators
equal fresh ones, and a bounded budget extends each chain state once and drains.
"""
from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarm.coalition.chains import EMPTY, BaseCache, GainEvaluator, apply, assignment_key
from swarm.coalition.ks_coal import KsCoalRobot, KsPacket, message_count
from swarm.coalition.ks_search import EPS, ChainSearch
from swarm.coalition.runner import run_ks_coal
from swarm.errors import SwarmError
from swarm.model.problem import IDLE
from swarm.model.team import TeamUtility
from swarm.transport.memory import MemoryNetwork
from tests.unit.coalition.ks_support import (
    FAST,
    assignments,
    deltas,
    drive,
    flat_two_tasks,
    odd_problems,
    problem_of,
)

# ---------------------------------------------------------------- (3) incremental gains

def _one_switch(data: Any) -> tuple[KsCoalRobot, Any, float, dict[Any, float]]:
    """A robot on an odd problem and a chain for it: (robot, the chain's delta, its exact
    gain, the exact gain of each delta that one switch of the robot makes of it)."""
    problem = data.draw(odd_problems(max_robots=5, graph="complete"))
    team = TeamUtility(problem)
    base = assignments(data, problem)
    delta = deltas(data, problem, base)
    i = data.draw(st.integers(0, problem.n_robots - 1))
    rb = KsCoalRobot(i, problem, team, 5, base)
    rho0 = team.rho(base)
    results = {}
    for m in problem.options(i):
        d = dict(delta)
        d[i] = m
        if m == base[i]:
            del d[i]
        d2 = tuple(sorted(d.items()))
        results[d2] = team.rho(apply(d2, base)) - rho0
    return rb, delta, team.rho(apply(delta, base)) - rho0, results


@FAST
@given(st.data())
def test_extend_gains_and_deltas_match_fresh_rho(data):
    """One robot appends each of its switches (its own task, idle and revisits included)
    to an arbitrary chain: deltas are the expected ones and gains equal rho recomputed."""
    rb, delta, g0, exact = _one_switch(data)
    rb.search.pending, rb.search.seen, rb.search.cand, rb.search.cand_gain = [], {}, EMPTY, EPS
    rb.search.extend(delta, 3, g0)
    assert len(rb.pending) == len(rb.search.options)
    assert {d for d, _, _ in rb.pending} == set(exact)
    for d, left, g in rb.pending:
        assert left == 2
        assert abs(g - exact[d]) <= 1e-9
    top = max(exact.values())
    if top > EPS + 1e-9:
        assert abs(rb.search.cand_gain - top) <= 1e-9 and exact[rb.search.cand] >= top - 1e-9
    elif top < EPS - 1e-9:
        assert rb.search.cand == EMPTY
    # dominance: the same chain with as many switches left adds nothing, with more it does
    rb.search.pending = []
    rb.search.extend(delta, 3, g0)
    assert rb.pending == []
    rb.search.extend(delta, 4, g0)
    assert len(rb.pending) == len(rb.search.options)


@FAST
@given(st.data())
def test_last_switch_keeps_the_best_exact_result(data):
    """A chain with one switch left is only evaluated: nothing is queued, the candidate is
    the best of its results if that beats the one held (within rounding of the exact
    rho), the chain's delta is marked as ended here, and the same chain again is dropped
    before anything is evaluated."""
    rb, delta, g0, exact = _one_switch(data)
    held = data.draw(st.sampled_from([EPS, 0.05, -1.0]))
    rb.search.pending, rb.search.seen, rb.search.cand, rb.search.cand_gain = [], {}, ((-1, -1),), held
    rb.search.extend(delta, 1, g0)
    assert rb.pending == [] and rb.search.seen.get(delta) == 0
    top = max(exact.values())
    if top > held + 1e-9:
        assert rb.search.cand in exact and exact[rb.search.cand] >= top - 1e-9
        assert abs(rb.search.cand_gain - exact[rb.search.cand]) <= 1e-9
    elif top < held - 1e-9:
        assert rb.search.cand == ((-1, -1),) and rb.search.cand_gain == held
    rb.search.cand, rb.search.cand_gain = ((-1, -1),), -10.0
    rb.search.extend(delta, 1, 0.0)  # dominated: not even the no-op is looked at
    assert rb.search.cand == ((-1, -1),)


@FAST
@given(odd_problems(max_robots=5, max_k=4, graph="connected"))
def test_every_emitted_gain_is_exact_with_revisits(problem):
    """drive() checks every packet's deltas and gains against rho recomputed."""
    drive(problem, problem.chain_budgets(4), 200)


# ---------------------------------------------------------------- (4) derived evaluators

@FAST
@given(st.data())
def test_derived_evaluator_equals_fresh(data):
    problem = data.draw(odd_problems(max_robots=5, graph="complete"))
    team = TeamUtility(problem)
    bases = BaseCache(team, size=2)  # tiny cache: evictions happen
    a0 = assignments(data, problem)
    ev = GainEvaluator(team, a0)
    for _ in range(data.draw(st.integers(1, 4))):
        a = assignments(data, problem)
        derived = GainEvaluator(team, a, parent=ev)
        fresh = GainEvaluator(team, a)
        cached = bases.get(assignment_key(a), a, ev)
        for e in (derived, cached):
            assert e.base_tuple == fresh.base_tuple
            assert e.masks == fresh.masks  # every task's members, as bitmasks
            assert e._values == fresh._values
            assert e.rho == fresh.rho == team.rho(a)
        d = deltas(data, problem, a)
        exact = team.rho(apply(d, a)) - team.rho(a)
        assert abs(derived.gain(d) - exact) <= 1e-9
        assert abs(fresh.gain(d) - exact) <= 1e-9
        ev = derived



# ---------------------------------------------------------------- budget (bounded work)

def _recording_runner(monkeypatch) -> list[KsCoalRobot]:
    """Make run_ks_coal's robots visible to the test (the runner does not return them)."""
    from swarm.coalition import runner

    made: list[KsCoalRobot] = []

    class Recording(KsCoalRobot):
        def __init__(self, *a: Any, **kw: Any) -> None:
            super().__init__(*a, **kw)
            made.append(self)

    monkeypatch.setattr(runner, "KsCoalRobot", Recording)
    return made


def test_budget_without_refresh_converges_with_drained_queues(monkeypatch):
    made = _recording_runner(monkeypatch)
    problem = flat_two_tasks(5)
    res = run_ks_coal(problem, np.full(5, 3), rounds=500, budget=2)
    assert res.converged and all(not rb.search.queue for rb in made)


def test_refresh_with_budget_is_refused():
    """Re-flooding every `refresh` rounds can outrun a bounded budget for ever (no round
    with every queue empty, so never certified): the combination is refused."""
    problem = flat_two_tasks(5)
    with pytest.raises(ValueError, match="refresh and budget"):
        run_ks_coal(problem, np.full(5, 3), rounds=50, budget=2, refresh=5)


def test_budget_extends_each_chain_state_once_per_best(monkeypatch):
    """Under a budget a chain state (delta, switches left) received twice on one best is
    extended once: the second copy is skipped without spending the budget, and the robots
    still converge with drained queues."""
    problem = flat_two_tasks(5)
    team = TeamUtility(problem)
    net = MemoryNetwork(problem.neighbours)
    extended: list[tuple[int, int, Any, int]] = []
    original = ChainSearch.extend

    def recording(self: ChainSearch, delta: Any, remaining: int, gain: float,
                  *own: Any) -> None:
        if delta or remaining != 3:  # not the robot's own root (k = 3)
            extended.append((self.i, assignment_key(self.evaluator.base), delta, remaining))
        original(self, delta, remaining, gain, *own)

    monkeypatch.setattr(ChainSearch, "extend", recording)
    robots = [KsCoalRobot(i, problem, team, 3, problem.initial, 0, None, 2) for i in range(5)]
    duplicates_offered = 0
    for _ in range(200):
        for i, rb in enumerate(robots):
            inbox = net.inbox(i)
            for env in inbox:  # every packet arrives twice
                if isinstance(env.payload, KsPacket) and env.payload.chains:
                    duplicates_offered += len(env.payload.chains)
            pkt = rb.step(inbox + inbox)
            if pkt is not None:
                net.broadcast(i, pkt, message_count(pkt))
        net.advance()
    assert duplicates_offered > 0 and extended
    assert len(extended) == len(set(extended))
    assert all(rb.idle for rb in robots) and len({rb.key for rb in robots}) == 1


def test_every_packet_says_something_under_budget():
    problem = flat_two_tasks(5)
    team = TeamUtility(problem)
    net = MemoryNetwork(problem.neighbours)
    robots = [KsCoalRobot(i, problem, team, 3, problem.initial, 0, None, 2) for i in range(5)]
    empty = 0
    for _ in range(200):
        for i, rb in enumerate(robots):
            pkt = rb.step(net.inbox(i))
            if pkt is not None:
                empty += not pkt.chains and pkt.best is None
                net.broadcast(i, pkt, message_count(pkt))
        net.advance()
    assert empty == 0


def test_invalid_initial_is_refused_or_repaired():
    problem = problem_of([{"id": 0, "tasks": []}, {"id": 1, "tasks": [0]}],
                 [{"id": 0, "utility": {"kind": "size_table", "table": [0.0, 5.0]}}])
    try:
        res = run_ks_coal(problem, np.ones(2, dtype=int), rounds=20, initial=np.array([0, IDLE]))
    except (ValueError, SwarmError):  # refusing with a clear error is fine
        return
    assert problem.is_valid(res.assignment)
