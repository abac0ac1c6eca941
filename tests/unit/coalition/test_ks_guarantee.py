"""KS-COAL's guarantee (docs/ks_coal.md): converged runs are K-serial stable within each
radio island, under refresh and after losses; the same inputs give the same result; the
K-serial checker agrees with a naive enumeration.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from swarm.coalition.exact import solve_exact
from swarm.coalition.ks_search import EPS
from swarm.coalition.kss import improving_chain
from swarm.coalition.runner import run_ks_coal
from swarm.model.problem import IDLE, problem_from_json
from swarm.model.team import TeamUtility
from swarm.transport.memory import MemoryNetwork
from tests.unit.coalition.ks_support import (
    FAST,
    DropRounds,
    assignments,
    component_violation,
    drive,
    odd_problems,
    path_trap,
    task_local,
)

# ---------------------------------------------------------------- (1) KSS at convergence

@FAST
@given(odd_problems(max_robots=5), st.sampled_from([0, 1, 3]))
def test_lossless_converged_is_kss_per_component(problem, budget):
    ks = problem.chain_budgets(2)
    robots, net, done = drive(problem, ks, 3000, budget=budget)
    assert all(rb.idle for rb in robots) and net.in_flight() == 0, "did not converge"
    assert component_violation(problem, robots, ks) is None
    res = run_ks_coal(problem, ks, rounds=3000, budget=budget)
    assert res.converged and res.consensus and res.rounds == done
    assert np.array_equal(res.assignment, np.array([rb.own_task for rb in robots]))
    assert problem.is_valid(res.assignment)
    if task_local(problem):  # islands share no task: the executed assignment is KSS too
        assert improving_chain(problem, res.assignment, ks) is None
        assert res.utility >= TeamUtility(problem).rho(problem.initial) - 1e-12


def test_islands_sharing_a_task_can_end_below_the_start_and_the_result_says_so():
    """The limit of the guarantee (docs/ks_coal.md, "Radio islands"): two islands that share
    a task each improve against a stale view of the other, and the executed assignment ends
    below the start while each island converged. The result says all of it."""
    problem = problem_from_json({
        "format": "coalition-problem/1",
        "robots": [{"id": 0, "tasks": [0, 1]}, {"id": 1, "tasks": [0, 1]}],
        "tasks": [{"id": 0, "utility": {"kind": "size_table", "table": [0.0, 2.0]}},
                  {"id": 1, "utility": {"kind": "size_table", "table": [0.0, 1.0]}}],
        "comm": [], "initial": {"0": 0, "1": 0}})
    res = run_ks_coal(problem, np.ones(2, dtype=int), rounds=20)
    assert res.converged and res.consensus
    # each robot alone moves to task 1 "because the other still covers task 0": 1.0 -> 0.5
    assert res.utility < TeamUtility(problem).rho(problem.initial)
    assert res.extra["islands"] == 2 and res.extra["islands_share_tasks"]
    assert res.extra["below_start"] and res.extra["island_converged"] == [True, True]
    joined = dataclasses.replace(problem, neighbours=((1,), (0,)))
    one = run_ks_coal(joined, np.ones(2, dtype=int), rounds=20)  # one island: no such fall
    assert one.extra["islands"] == 1 and not one.extra["below_start"]
    assert not one.extra["islands_share_tasks"] and one.extra["island_converged"] == [True]


@FAST
@given(odd_problems(max_robots=4, graph="complete"))
def test_complete_graph_k_equal_n_is_optimal_on_odd_problems(problem):
    n = problem.n_robots
    res = run_ks_coal(problem, np.full(n, max(n, 1)), rounds=500)
    assert res.converged and res.consensus
    assert abs(res.utility - solve_exact(problem)[1]) <= 1e-9


def test_relay_needs_a_no_op_switch():
    """Path 0-1-2: robots 0 and 2 must both join task 1 (robot 1 cannot); the chain from 0
    reaches 2 only through a no-op switch of robot 1."""
    problem = problem_from_json({
        "format": "coalition-problem/1",
        "robots": [{"id": 0, "tasks": [0, 1]}, {"id": 1, "tasks": [0]}, {"id": 2, "tasks": [0, 1]}],
        "tasks": [{"id": 0, "utility": {"kind": "size_table", "table": [0.0, 1.0, 2.0, 3.0]}},
                  {"id": 1, "utility": {"kind": "size_table", "table": [0.0, 0.0, 10.0]}}],
        "comm": [[0, 1], [1, 2]], "initial": {"0": 0, "1": 0, "2": 0}})
    for k0, want in ((3, 5.5), (2, 1.5)):
        ks = np.array([k0, 1, 1])
        res = run_ks_coal(problem, ks, rounds=100)
        assert res.converged and res.utility == want
        assert improving_chain(problem, res.assignment, ks) is None


def test_chain_that_revisits_its_root():
    """Path 0-1-2 with the root in the middle: all three must move, so robot 1's chain
    goes 1 -> 0 -> 1 (no-op) -> 2: four switches for three robots."""
    problem = problem_from_json({
        "format": "coalition-problem/1",
        "robots": [{"id": i, "tasks": [0, 1]} for i in range(3)],
        "tasks": [{"id": 0, "utility": {"kind": "size_table", "table": [0.0, 1.0, 2.0, 3.0]}},
                  {"id": 1, "utility": {"kind": "size_table", "table": [0.0, 0.0, 0.0, 30.0]}}],
        "comm": [[0, 1], [1, 2]], "initial": {"0": 0, "1": 0, "2": 0}})
    for k1, want in ((4, 15.0), (3, 1.5)):
        ks = np.array([1, k1, 1])
        res = run_ks_coal(problem, ks, rounds=100)
        assert res.converged and res.utility == want
        assert improving_chain(problem, res.assignment, ks) is None


def test_going_idle_is_an_option():
    problem = problem_from_json({
        "format": "coalition-problem/1",
        "robots": [{"id": 0, "tasks": [0]}, {"id": 1, "tasks": [0]}],
        "tasks": [{"id": 0, "utility": {"kind": "size_table", "table": [0.0, 5.0, 1.0]}}],
        "initial": {"0": 0, "1": 0}})
    res = run_ks_coal(problem, np.ones(2, dtype=int), rounds=50)
    assert res.converged and res.utility == 5.0
    assert sorted(res.assignment.tolist()) == [IDLE, 0]


# ---------------------------------------------------------------- (1) refresh

# (n, refresh, whether the period is long enough to find the trap's optimum, 5 n)
@pytest.mark.parametrize("n,refresh,long_period", [
    (3, 3, True), (4, 5, True), (5, 7, True),
    (3, 1, False), (3, 2, False), (4, 4, False), (5, 3, False), (5, 6, False)])
def test_refresh_lossless_converged_is_kss(n, refresh, long_period):
    problem = path_trap(n)
    ks = problem.chain_budgets(1)
    res = run_ks_coal(problem, ks, rounds=400, refresh=refresh)
    assert res.converged and res.consensus
    assert improving_chain(problem, res.assignment, ks) is None
    if long_period:
        assert res.utility == 5.0 * n


def test_refresh_heals_after_one_lost_round():
    # path_trap(3) mirrored: the long chain is rooted at robot 0, which also makes the first improvement
    problem = problem_from_json({
        "format": "coalition-problem/1",
        "robots": [{"id": 0, "tasks": [0, 1], "k": 3}, {"id": 1, "tasks": [0, 1], "k": 1},
                   {"id": 2, "tasks": [0, 1], "k": 1}],
        "tasks": [{"id": 0, "utility": {"kind": "size_table", "table": [0.0, 1.0, 2.0, 3.0]}},
                  {"id": 1, "utility": {"kind": "size_table", "table": [0.0, 0.0, 0.0, 30.0]}}],
        "comm": [[0, 1], [1, 2]], "initial": {"1": 0, "2": 0}})
    ks = problem.chain_budgets(1)
    refresh = int(ks.max()) + 2
    net = DropRounds(problem.neighbours, {1})  # everything sent in the 2nd round is lost
    robots, net, _ = drive(problem, ks, 12 * refresh, refresh=refresh, net=net)
    assert net.counters.dropped > 0
    assert component_violation(problem, robots, ks) is None


@settings(max_examples=25, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(odd_problems(max_robots=4, max_k=3), st.integers(0, 3))
def test_lossy_then_healed_bests_monotone_valid_and_agree(problem, seed):
    """Loss, delay and reordering, then healing: every best is valid, exact and monotone
    at every step (checked inside drive), and each component ends on one best."""
    ks = problem.chain_budgets(2)
    refresh = int(ks.max()) + 2
    net = MemoryNetwork(problem.neighbours, seed=seed, loss=0.3, max_delay=2, reorder=True)
    robots, net, _ = drive(problem, ks, 12 + 8 * refresh, refresh=refresh, net=net, heal_at=12)
    comps = problem.components
    for c in set(comps.tolist()):
        assert len({robots[i].key for i in np.flatnonzero(comps == c)}) == 1



# ---------------------------------------------------------------- (6) determinism

@FAST
@given(odd_problems(), st.sampled_from([0, 2]))
def test_same_inputs_same_result(problem, budget):
    ks = problem.chain_budgets(3)

    def strip(res):
        return (res.to_json(problem) | {"wall_s": 0},
                [{k: v for k, v in h.items() if k != "wall_s"} for h in res.history])

    assert strip(run_ks_coal(problem, ks, 300, budget=budget)) == \
        strip(run_ks_coal(problem, ks, 300, budget=budget))
    runs = []
    for _ in range(2):
        net = MemoryNetwork(problem.neighbours, seed=5, loss=0.2, max_delay=1, reorder=True)
        robots, net, _ = drive(problem, ks, 30, refresh=4, net=net)
        runs.append(([rb.best.tolist() for rb in robots], net.counters.as_dict()))
    assert runs[0] == runs[1]



# ---------------------------------------------------------------- the checker itself

def _naive_improving(problem, assign, ks):
    team = TeamUtility(problem)
    rho0 = team.rho(assign)

    def walk(a, last, left):
        if team.rho(a) > rho0 + EPS:
            return True
        if left == 0:
            return False
        for j in problem.neighbours[last]:
            for m in problem.options(j):
                b = a.copy()
                b[j] = m
                if walk(b, j, left - 1):
                    return True
        return False

    for root in range(problem.n_robots):
        for m in problem.options(root):
            a = assign.copy()
            a[root] = m
            if walk(a, root, int(ks[root]) - 1):
                return True
    return False


@FAST
@given(st.data())
def test_checker_agrees_with_naive_enumeration(data):
    problem = data.draw(odd_problems(max_robots=3, max_tasks=2, max_k=3))
    a = assignments(data, problem)
    ks = problem.chain_budgets(1)
    assert (improving_chain(problem, a, ks) is not None) == _naive_improving(problem, a, ks)
