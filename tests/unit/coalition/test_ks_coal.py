"""KS-COAL's guarantee (paper Def. 5, Theorem 1, Corollary 1) on random small problems."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from swarm.coalition.algorithms import solve
from swarm.coalition.exact import solve_exact
from swarm.coalition.ks_coal import KsCoalRobot, message_count
from swarm.coalition.kss import improving_chain, is_kss
from swarm.coalition.rounds import quiet
from swarm.coalition.runner import run_ks_coal
from swarm.model.team import TeamUtility
from swarm.transport.memory import MemoryNetwork
from tests.unit.coalition.problems import problems, trap_problem

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@SETTINGS
@given(problems())
def test_converged_result_is_kss_with_consensus(problem):
    ks = problem.chain_budgets(2)
    res = run_ks_coal(problem, ks, rounds=500)
    assert res.converged
    assert res.consensus
    assert improving_chain(problem, res.assignment, ks) is None
    team = TeamUtility(problem)
    assert res.utility >= team.rho(problem.initial) - 1e-12


@SETTINGS
@given(problems(max_robots=4, max_tasks=3, complete=True))
def test_complete_graph_with_k_equal_n_is_optimal(problem):
    n = problem.n_robots
    res = run_ks_coal(problem, np.full(n, n), rounds=500)
    _, optimum = solve_exact(problem)
    assert res.converged and res.consensus
    assert abs(res.utility - optimum) <= 1e-9


def test_trap_escaped_by_k2_not_by_k1():
    problem = trap_problem()
    k1 = solve(problem, "ks", k=1)
    k2 = solve(problem, "ks", k=2)
    assert k1.converged and k2.converged
    assert k1.utility == 1.0  # the Nash-stable start
    assert is_kss(problem, k1.assignment, np.ones(2, dtype=int))
    assert not is_kss(problem, k1.assignment, np.full(2, 2))
    assert k2.utility == 5.0
    assert problem.assignment_to_ids(k2.assignment) == {0: 1, 1: 1}


@SETTINGS
@given(problems(max_k=3))
def test_growing_chain_budget_converges_to_the_full_budgets_kss(problem):
    """Chains that start at one switch and grow on a quiet best (NAC's schedule) certify
    the same guarantee as the fixed budget: no improving chain of up to k_i switches."""
    ks = problem.chain_budgets(3)
    res = run_ks_coal(problem, ks, rounds=2000, k_start=1)
    assert res.converged and res.consensus
    assert improving_chain(problem, res.assignment, ks) is None
    # and with the periodic re-sending of a faulty radio's runs, converged means the same
    resent = run_ks_coal(problem, ks, rounds=2000, k_start=1, refresh=int(ks.max()) + 2)
    assert resent.converged and resent.consensus
    assert improving_chain(problem, resent.assignment, ks) is None


@SETTINGS
@given(problems(max_robots=5))
def test_growing_chain_budget_under_a_work_budget_converges_to_kss(problem):
    ks = np.full(problem.n_robots, 2)
    res = run_ks_coal(problem, ks, rounds=4000, k_start=1, budget=2)
    assert res.converged and res.consensus
    assert is_kss(problem, res.assignment, ks)


def test_growing_chain_budget_escapes_the_trap_k1_stops_in():
    """On the trap a k = 1 search stops at once; the grown budget goes on to the 2-chain."""
    problem = trap_problem()
    res = run_ks_coal(problem, np.full(2, 2), rounds=50, k_start=1)
    assert res.converged and res.utility == 5.0


def test_growing_chain_budget_roots_one_switch_chains_until_quiet():
    problem = trap_problem()
    team = TeamUtility(problem)
    robot = KsCoalRobot(0, problem, team, 2, problem.initial, k_start=1)
    assert robot.k == 1 and robot.pending == [] and not robot.idle  # not yet at its k
    pkt = robot.step([])  # quiet round: its best did not change
    assert robot.k == 2 and pkt is not None and pkt.chains  # now it roots 2-switch chains
    with pytest.raises(ValueError, match="k_start"):
        KsCoalRobot(0, problem, team, 2, problem.initial, k_start=3)


def test_same_seed_same_result():
    problem = trap_problem()
    a = solve(problem, "random_k", seed=3)
    b = solve(problem, "random_k", seed=3)
    assert a.to_json(problem) | {"wall_s": 0} == b.to_json(problem) | {"wall_s": 0}


def _run_lossy(problem, ks, seed, lossy_rounds, loss=0.2):
    """Robots over a lossy, delaying, reordering radio that heals after `lossy_rounds`."""
    team = TeamUtility(problem)
    net = MemoryNetwork(problem.neighbours, seed=seed, loss=loss, max_delay=2, reorder=True)
    refresh = int(ks.max()) + 2
    robots = [KsCoalRobot(i, problem, team, int(ks[i]), problem.initial, refresh)
              for i in range(problem.n_robots)]
    start = team.rho(problem.initial)
    trace = [[rb.best_u for rb in robots]]
    for r in range(lossy_rounds + 6 * refresh):
        if r == lossy_rounds:
            net.set_faults()  # losses stop
        for i, rb in enumerate(robots):
            pkt = rb.step(net.inbox(i))
            if pkt is not None:
                net.broadcast(i, pkt, message_count(pkt))
        net.advance()
        trace.append([rb.best_u for rb in robots])
    return robots, np.array(trace), start, net


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems(max_robots=5))
def test_loss_and_reordering_then_heal_gives_kss(problem):
    ks = problem.chain_budgets(2)
    robots, trace, start, _ = _run_lossy(problem, ks, seed=1, lossy_rounds=15)
    assert np.all(np.diff(trace, axis=0) >= -1e-12), "a robot's best went down"
    assert trace[0].min() >= start - 1e-12
    assert len({rb.key for rb in robots}) == 1
    final = robots[0].best
    assert is_kss(problem, final, ks)


def test_loss_is_actually_injected():
    problem = trap_problem()
    robots, _, _, net = _run_lossy(problem, problem.chain_budgets(2), seed=0, lossy_rounds=40, loss=0.5)
    assert net.counters.dropped > 0
    assert robots[0].best_u == 5.0


def test_network_delivers_to_neighbours_only():
    net = MemoryNetwork([(1,), (0, 2), (1,)])
    net.broadcast(0, "hello", 1)
    net.advance()
    assert [e.payload for e in net.inbox(1)] == ["hello"]
    assert net.inbox(2) == [] and net.inbox(0) == []
    assert net.counters.packets == 1 and net.counters.messages == 1


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems(max_robots=5))
def test_bounded_work_per_round_still_converges_to_kss(problem):
    """A budget of 2 chain extensions per robot and round delays chains but drops none: the
    run still ends in a K-serial stable consensus. (Not always in more rounds than an
    unbounded run: the budget changes the order chains are explored in, and the unbounded
    run may spend rounds passing on chains the bounded one never made.)"""
    ks = problem.chain_budgets(2)
    slow = run_ks_coal(problem, ks, rounds=2000, budget=2)
    assert slow.converged and slow.consensus
    assert is_kss(problem, slow.assignment, ks)


@SETTINGS
@given(problems(max_robots=5, max_k=3))
def test_gains_carried_in_chains_are_exact(problem):
    """Eq. (8): the gain a robot computes locally, switch by switch, equals rho after the
    chain minus rho before, recomputed from scratch."""
    from swarm.coalition.chains import apply

    team = TeamUtility(problem)
    ks = problem.chain_budgets(3)
    net = MemoryNetwork(problem.neighbours)
    robots = [KsCoalRobot(i, problem, team, int(ks[i]), problem.initial)
              for i in range(problem.n_robots)]
    checked = 0
    for _ in range(6):
        for i, rb in enumerate(robots):
            pkt = rb.step(net.inbox(i))
            if pkt is None:
                continue
            for delta, _, gain in pkt.chains:
                exact = team.rho(apply(delta, rb.best)) - rb.best_u
                assert abs(gain - exact) <= 1e-9
                checked += 1
            net.broadcast(i, pkt, message_count(pkt))
        net.advance()
    assert checked > 0 or all(len(problem.options(i)) == 1 for i in range(problem.n_robots)) \
        or all(k == 1 for k in ks)


@SETTINGS
@given(problems(max_robots=5), st.sampled_from([0, 1]), st.booleans())
def test_an_idle_robot_whose_neighbours_kept_silent_does_nothing_next_round(problem, budget, grow):
    """What the lockstep clock relies on to skip a quiet robot (swarm.coalition.rounds.quiet):
    its step returns None and changes nothing but its round count."""
    team = TeamUtility(problem)
    ks = problem.chain_budgets(2)
    net = MemoryNetwork(problem.neighbours)
    robots = [KsCoalRobot(i, problem, team, int(ks[i]), problem.initial, budget=budget,
                          k_start=1 if grow else None) for i in range(problem.n_robots)]
    senders: set[int] = set()
    idle = [False] * problem.n_robots
    seen_quiet = 0
    for _ in range(60):
        spoke = set()
        for i, rb in enumerate(robots):
            still = quiet(idle[i], problem.neighbours[i], senders)
            before = (rb.best.copy(), rb.key, rb.best_u, rb.k, list(rb.pending),
                      len(rb.search.queue))
            inbox = net.inbox(i)
            pkt = rb.step(inbox)
            if still:
                seen_quiet += 1
                assert inbox == [] and pkt is None
                after = (rb.best, rb.key, rb.best_u, rb.k, list(rb.pending), len(rb.search.queue))
                assert np.array_equal(before[0], after[0]) and before[1:] == after[1:]
                assert rb.idle
            if pkt is not None:
                spoke.add(i)
                net.broadcast(i, pkt, message_count(pkt))
            idle[i] = rb.idle
        net.advance()
        senders = spoke
    assert seen_quiet > 0 or problem.n_robots == 0
