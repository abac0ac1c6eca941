"""KS-COAL's consensus and merge (swarm/coalition/ks_consensus.py): what a robot adopts is a
valid best not below the top one received, and independent improvements are merged.
"""
from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from swarm.coalition.chains import assignment_key
from swarm.coalition.ks_coal import KsCoalRobot, KsPacket
from swarm.model.problem import IDLE, problem_from_json
from swarm.model.team import TeamUtility
from swarm.transport.base import Envelope
from tests.unit.coalition.ks_support import (
    FAST,
    assignments,
    odd_problems,
)

# ---------------------------------------------------------------- (5) consensus and merge

@FAST
@given(st.data())
def test_consensus_result_is_valid_and_not_below_top(data):
    problem = data.draw(odd_problems(max_robots=5, graph="complete"))
    team = TeamUtility(problem)
    own = assignments(data, problem)
    rb = KsCoalRobot(0, problem, team, 2, own)
    old = (rb.best_u, rb.key)
    bests = [assignments(data, problem) for _ in range(data.draw(st.integers(0, 4)))]
    inbox = [Envelope(1, KsPacket(assignment_key(b), team.rho(b), tuple(b.tolist()), ()))
             for b in bests]
    junk = 0
    if data.draw(st.booleans()):  # a wrong fingerprint, a wrong shape, an incapable task
        b = bests[0] if bests else own
        inbox.append(Envelope(2, KsPacket(assignment_key(b) ^ 1, 1e9, tuple(b.tolist()), ())))
        bad = tuple(b.tolist()) + (IDLE,)
        inbox.append(Envelope(2, KsPacket(assignment_key(np.array(bad)), 1e9, bad, ())))
        junk = 2
        if problem.n_tasks:
            inc = b.copy()
            inc[0] = problem.n_tasks  # out of range
            inbox.append(Envelope(2, KsPacket(assignment_key(inc), 1e9, tuple(inc.tolist()), ())))
            junk += 1
    rb._consensus(data.draw(st.permutations(inbox)))
    assert rb.rejected >= junk
    assert problem.is_valid(rb.best)
    assert rb.key == assignment_key(rb.best)
    assert abs(rb.best_u - team.rho(rb.best)) <= 1e-12
    assert (rb.best_u, rb.key) >= old
    if bests:
        top = max((team.rho(b), assignment_key(b)) for b in bests)
        if top > old:
            assert rb.best_u >= top[0]
        else:
            assert (rb.best_u, rb.key) == old


def test_merge_keeps_two_independent_improvements():
    problem = problem_from_json({
        "format": "coalition-problem/1",
        "robots": [{"id": 0, "tasks": [0]}, {"id": 1, "tasks": [1]}, {"id": 2, "tasks": [0, 1]}],
        "tasks": [{"id": 0, "utility": {"kind": "size_table", "table": [0.0, 1.0]}},
                  {"id": 1, "utility": {"kind": "size_table", "table": [0.0, 2.0]}}]})
    team = TeamUtility(problem)
    rb = KsCoalRobot(2, problem, team, 1, problem.initial)
    a = np.array([0, IDLE, IDLE])
    b = np.array([IDLE, 1, IDLE])
    inbox = [Envelope(s, KsPacket(assignment_key(x), team.rho(x), tuple(x.tolist()), ()))
             for s, x in ((0, a), (1, b))]
    rb._consensus(inbox)
    assert rb.best.tolist() == [0, 1, IDLE] and rb.best_u == 1.5
