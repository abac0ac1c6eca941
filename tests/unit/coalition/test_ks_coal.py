"""KS-COAL's guarantee (paper Def. 5, Theorem 1, Corollary 1) on random small problems."""
from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings

from swarm.coalition.algorithms import solve
from swarm.coalition.chains import BaseCache
from swarm.coalition.exact import solve_exact
from swarm.coalition.ks_coal import KsCoalRobot, message_count
from swarm.coalition.kss import improving_chain, is_kss
from swarm.coalition.rounds import exchange_round, skips_quiet_rounds
from swarm.coalition.runner import run_ks_coal
from swarm.config import load_scenario
from swarm.episode import snapshot_problem
from swarm.model.team import TeamUtility
from swarm.transport.memory import MemoryNetwork
from tests.unit.coalition.problems import problems, trap_problem

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@SETTINGS
@given(problems())
def test_converged_result_is_kss_with_consensus(problem):
    ks = problem.ks(2)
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


def test_same_seed_same_result():
    problem = trap_problem()
    a = solve(problem, "random_k", seed=3)
    b = solve(problem, "random_k", seed=3)
    assert a.to_json(problem) | {"wall_s": 0} == b.to_json(problem) | {"wall_s": 0}


def _run_lossy(problem, ks, seed, lossy_rounds, loss=0.2):
    """Robots over a lossy, delaying, reordering radio that heals after `lossy_rounds`."""
    team = TeamUtility(problem)
    net = MemoryNetwork(problem.neighbors, seed=seed, loss=loss, max_delay=2, reorder=True)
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
    ks = problem.ks(2)
    robots, trace, start, _ = _run_lossy(problem, ks, seed=1, lossy_rounds=15)
    assert np.all(np.diff(trace, axis=0) >= -1e-12), "a robot's best went down"
    assert trace[0].min() >= start - 1e-12
    assert len({rb.key for rb in robots}) == 1
    final = robots[0].best
    assert is_kss(problem, final, ks)


def test_loss_is_actually_injected():
    problem = trap_problem()
    robots, _, _, net = _run_lossy(problem, problem.ks(2), seed=0, lossy_rounds=40, loss=0.5)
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
    """A budget of 2 chain extensions per robot and round delays chains but drops none."""
    ks = problem.ks(2)
    full = run_ks_coal(problem, ks, rounds=500)
    slow = run_ks_coal(problem, ks, rounds=2000, budget=2)
    assert slow.converged and slow.consensus
    assert is_kss(problem, slow.assignment, ks)
    assert slow.rounds >= full.rounds


@SETTINGS
@given(problems(max_robots=5, max_k=3))
def test_gains_carried_in_chains_are_exact(problem):
    """Eq. (8): the gain a robot computes locally, switch by switch, equals rho after the
    chain minus rho before, recomputed from scratch."""
    from swarm.coalition.chains import apply

    team = TeamUtility(problem)
    ks = problem.ks(3)
    net = MemoryNetwork(problem.neighbors)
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


def _trace(problem, ks, rounds: int, skip: bool, budget: int = 0):
    """Per round: every robot's best (key, rho) and idleness, and the packets and messages
    sent so far; and how many robot-rounds were skipped."""
    team = TeamUtility(problem)
    bases = BaseCache(team)
    robots = [KsCoalRobot(i, problem, team, int(ks[i]), problem.initial, 0, bases, budget)
              for i in range(problem.n_robots)]
    net = MemoryNetwork(problem.neighbors)
    trace = []
    for _ in range(rounds):
        exchange_round(robots, net, message_count, skip_quiet=skip)
        trace.append(([(rb.key, rb.best_u, rb.idle, rb.own_task) for rb in robots],
                      net.counters.packets, net.counters.messages))
    return trace, sum(rounds - rb.round for rb in robots)


@SETTINGS
@given(problems(max_robots=5, max_k=3))
def test_skipping_quiet_rounds_changes_nothing(problem):
    """An idle KS-COAL robot that hears nothing may skip the round (the lockstep clock does
    not call it: `skips_quiet_rounds`): every round's bests, idleness and traffic are the
    same as when every robot steps every round."""
    ks = problem.ks(2)
    full, none_skipped = _trace(problem, ks, 30, skip=False)
    quiet, _ = _trace(problem, ks, 30, skip=True)
    assert none_skipped == 0 and quiet == full


def test_skipping_quiet_rounds_on_the_default_snapshot():
    """The same on a 120-robot problem of the default scenario, KS2 with the scenario's
    chain budget, over the clock's 20 rounds: a sixth or more of the robot-rounds skipped."""
    cfg = load_scenario("default")
    problem = snapshot_problem(cfg, 0, 12)
    ks = problem.ks(2)
    budget = cfg.coordination.chains_per_round
    full, _ = _trace(problem, ks, cfg.coordination.rounds, skip=False, budget=budget)
    quiet, skipped = _trace(problem, ks, cfg.coordination.rounds, skip=True, budget=budget)
    assert quiet == full
    assert skipped >= problem.n_robots * cfg.coordination.rounds / 6, skipped
    assert skips_quiet_rounds("ks2") and skips_quiet_rounds("nac")
    assert not skips_quiet_rounds("greedy_ne") and not skips_quiet_rounds("fast_max_sum")
