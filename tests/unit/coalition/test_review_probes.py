"""Review probes for KS-COAL (docs/ks_coal.md): adversarial properties and
targeted cases for the robot state machine, chain gains, evaluators, consensus and the
runner.

Every test here passes on correct behaviour. Tests marked `xfail(strict=True)` reproduce
bugs found in review (the reason says which); once a bug is fixed, its xfail test starts
to pass, strict xfail then reports it, and the mark should be removed.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from swarm.coalition.chains import EMPTY, BaseCache, GainEvaluator, apply, assignment_key
from swarm.coalition.exact import solve_exact
from swarm.coalition.ks_checks import BAD, own_if_well_formed
from swarm.coalition.ks_coal import KsCoalRobot, KsPacket, message_count
from swarm.coalition.ks_search import EPS, ChainSearch
from swarm.coalition.kss import _search_root, improving_chain
from swarm.coalition.runner import run_ks_coal
from swarm.errors import SwarmError
from swarm.model.problem import IDLE, CoalitionProblem, problem_from_json
from swarm.model.team import TeamUtility
from swarm.protocol.codec import decode, encode
from swarm.protocol.messages import CoalitionPacket
from swarm.transport.base import Envelope
from swarm.transport.memory import MemoryNetwork
from tests.unit.coalition.problems import robot_specs, utility_specs

FAST = settings(max_examples=150, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


# ---------------------------------------------------------------- problems

@st.composite
def tie_specs(draw: Any, n_robots: int) -> dict[str, Any]:
    """Utilities with many exact ties, thresholds (traps) and non-monotone tables."""
    if draw(st.booleans()):
        rest = draw(st.lists(st.sampled_from([0.0, 1.0, 2.0, 6.0]), min_size=1, max_size=4))
        return {"kind": "size_table", "table": [0.0] + rest}
    w = {str(i): 1.0 for i in range(n_robots) if draw(st.booleans())}
    return {"kind": "weighted_cap", "value": 2.0, "cap": draw(st.sampled_from([1.0, 2.0])),
            "w": w}


@st.composite
def odd_problems(draw: Any, max_robots: int = 4, max_tasks: int = 3, max_k: int = 4,
                 graph: str = "any", min_robots: int = 1) -> CoalitionProblem:
    """Small problems with the corners the standard strategy avoids: one robot, zero tasks,
    robots with no capable task, k above N, ties, and (graph="any") disconnected graphs."""
    n = draw(st.integers(min_robots, max_robots))
    m = draw(st.integers(0, max_tasks))
    tasks = [{"id": t, "utility": draw(st.one_of(utility_specs(n), tie_specs(n)))}
             for t in range(m)]
    robots, initial = robot_specs(draw, n, m, max_k, min_tasks=0)
    data: dict[str, Any] = {"format": "coalition-problem/1", "robots": robots, "tasks": tasks,
                            "initial": initial}
    pairs = [[a, b] for a in range(n) for b in range(a + 1, n)]
    if graph == "any" and pairs and draw(st.booleans()):
        data["comm"] = draw(st.lists(st.sampled_from(pairs), unique_by=tuple))
    elif graph in ("any", "connected") and n >= 2 and draw(st.booleans()):
        edges = {(draw(st.integers(0, i - 1)), i) for i in range(1, n)}
        data["comm"] = [list(e) for e in sorted(edges)]
    return problem_from_json(data)


def assignments(data: Any, problem: CoalitionProblem) -> np.ndarray:
    return np.array([data.draw(st.sampled_from(problem.options(i)))
                     for i in range(problem.n_robots)], dtype=np.int64)


def deltas(data: Any, problem: CoalitionProblem, base: np.ndarray) -> tuple:
    """A canonical delta on `base`: sorted, one entry per robot, each differing from base."""
    out = []
    for i in range(problem.n_robots):
        alts = [m for m in problem.options(i) if m != base[i]]
        if alts and data.draw(st.booleans()):
            out.append((i, data.draw(st.sampled_from(alts))))
    return tuple(out)


def path_trap(n: int) -> CoalitionProblem:
    """Path 0-1-...-(n-1). Robot 0 starts idle, the others on task 0; robot 0 joining task 0
    is the only single-switch improvement (found in round 1, then flooded along the path).
    Task 1 pays only when all n robots are on it, so the all-task-1 assignment (rho 5n) is
    reached only by a chain of n switches, and only robot n-1 has k = n."""
    return problem_from_json({
        "format": "coalition-problem/1",
        "robots": [{"id": i, "tasks": [0, 1], "k": n if i == n - 1 else 1} for i in range(n)],
        "tasks": [{"id": 0, "utility": {"kind": "size_table",
                                        "table": [float(x) for x in range(n + 1)]}},
                  {"id": 1, "utility": {"kind": "size_table",
                                        "table": [0.0] * n + [10.0 * n]}}],
        "comm": [[i, i + 1] for i in range(n - 1)],
        "initial": {str(i): 0 for i in range(1, n)}})


# ---------------------------------------------------------------- checks

def component_violation(problem: CoalitionProblem, robots: list[KsCoalRobot],
                        ks: np.ndarray) -> list | None:
    """Per component: every robot holds one best, and no chain rooted in the component
    improves it (kss's own search, restricted to the component's roots)."""
    team = TeamUtility(problem)
    comps = problem.components
    for c in sorted(set(comps.tolist())):
        members = np.flatnonzero(comps == c)
        assert len({robots[i].key for i in members}) == 1, f"component {c} disagrees"
        best = robots[int(members[0])].best
        rho0 = team.rho(best)
        for root in members.tolist():
            found = _search_root(problem, team, best, rho0, root, int(ks[root]), EPS)
            if found is not None:
                return found
    return None


def task_local(problem: CoalitionProblem) -> bool:
    """No task is shared by robots of two communication components."""
    comps = problem.components
    for m in range(problem.n_tasks):
        owners = {int(comps[i]) for i in range(problem.n_robots) if m in problem.robots[i].tasks}
        if len(owners) > 1:
            return False
    return True


def check_robot(problem: CoalitionProblem, team: TeamUtility, rb: KsCoalRobot,
                prev_u: float) -> None:
    assert problem.is_valid(rb.best), "a robot holds an invalid best"
    assert rb.key == assignment_key(rb.best)
    assert abs(rb.best_u - team.rho(rb.best)) <= 1e-12, "best_u is not rho(best)"
    assert rb.best_u >= prev_u, "a robot's best went down"


def check_packet(problem: CoalitionProblem, team: TeamUtility, rb: KsCoalRobot,
                 pkt: KsPacket, kmax: int) -> None:
    assert pkt.key == rb.key
    assert pkt.best is None or pkt.best == tuple(rb.best.tolist())
    for delta, left, gain in pkt.chains:
        assert 1 <= left <= kmax - 1, "a chain with no switch left was forwarded"
        robots = [r for r, _ in delta]
        assert robots == sorted(set(robots)), "delta not canonical"
        for r, t in delta:
            assert t != rb.best[r], "delta keeps a robot's base task"
            assert t in problem.options(r), "delta puts a robot on an incapable task"
        exact = team.rho(apply(delta, rb.best)) - rb.best_u
        assert abs(gain - exact) <= 1e-9, "carried gain differs from rho recomputed"


def drive(problem: CoalitionProblem, ks: np.ndarray, rounds: int, *, refresh: int = 0,
          budget: int = 0, net: MemoryNetwork | None = None, heal_at: int | None = None,
          stop_when_done: bool = True) -> tuple[list[KsCoalRobot], MemoryNetwork, int]:
    """The runner's loop, with every robot and packet checked after every step."""
    team = TeamUtility(problem)
    net = net if net is not None else MemoryNetwork(problem.neighbors)
    bases = BaseCache(team)
    robots = [KsCoalRobot(i, problem, team, int(ks[i]), problem.initial, refresh, bases, budget)
              for i in range(problem.n_robots)]
    prev = [rb.best_u for rb in robots]
    for rb in robots:
        assert rb.best_u == team.rho(problem.initial)
    done = 0
    for r in range(rounds):
        if heal_at is not None and r == heal_at:
            net.set_faults()
        quiet = True
        for i, rb in enumerate(robots):
            pkt = rb.step(net.inbox(i))
            check_robot(problem, team, rb, prev[i])
            prev[i] = rb.best_u
            if pkt is not None:
                check_packet(problem, team, rb, pkt, int(max(ks, default=1)))
                net.broadcast(i, pkt, message_count(pkt))
            quiet = quiet and rb.idle
        net.advance()
        done = r + 1
        if stop_when_done and not refresh and quiet and net.in_flight() == 0:
            break
    return robots, net, done


class DropRounds(MemoryNetwork):
    """A radio that loses every packet sent in the given rounds (0-based) and nothing else."""

    def __init__(self, neighbors: Any, drop: set[int]) -> None:
        super().__init__(neighbors)
        self.drop = drop

    def advance(self) -> None:
        if self.round in self.drop:
            self.counters.dropped += len(self._outgoing)
            self._outgoing = []
        super().advance()


# ---------------------------------------------------------------- (1) KSS at convergence

@FAST
@given(odd_problems(max_robots=5), st.sampled_from([0, 1, 3]))
def test_lossless_converged_is_kss_per_component(problem, budget):
    ks = problem.ks(2)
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


@pytest.mark.xfail(strict=True, reason=(
    "LIMITATION (docs/ks_coal.md says only that KSS of the executed assignment is 'only "
    "guaranteed within an island'): radio islands that share a task each improve against "
    "a stale view of the other, and the executed assignment ends BELOW the initial one "
    "while the result says converged=True, consensus=True"))
def test_islands_sharing_a_task_do_not_end_below_the_start():
    problem = problem_from_json({
        "format": "coalition-problem/1",
        "robots": [{"id": 0, "tasks": [0, 1]}, {"id": 1, "tasks": [0, 1]}],
        "tasks": [{"id": 0, "utility": {"kind": "size_table", "table": [0.0, 2.0]}},
                  {"id": 1, "utility": {"kind": "size_table", "table": [0.0, 1.0]}}],
        "comm": [], "initial": {"0": 0, "1": 0}})
    res = run_ks_coal(problem, np.ones(2, dtype=int), rounds=20)
    assert res.converged and res.consensus
    # each robot alone moves to task 1 "because the other still covers task 0": 1.0 -> 0.5
    assert res.utility >= TeamUtility(problem).rho(problem.initial)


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

@pytest.mark.parametrize("n,refresh", [(3, 3), (4, 5), (5, 7)])
def test_refresh_lossless_long_period_is_kss(n, refresh):
    problem = path_trap(n)
    ks = problem.ks(1)
    res = run_ks_coal(problem, ks, rounds=400, refresh=refresh)
    assert res.converged and res.consensus
    assert improving_chain(problem, res.assignment, ks) is None
    assert res.utility == 5.0 * n


@pytest.mark.parametrize("n,refresh", [(3, 1), (3, 2), (4, 4), (5, 3), (5, 6)])
def test_refresh_lossless_converged_is_kss(n, refresh):
    problem = path_trap(n)
    ks = problem.ks(1)
    res = run_ks_coal(problem, ks, rounds=400, refresh=refresh)
    assert res.converged and res.consensus
    assert improving_chain(problem, res.assignment, ks) is None


def test_refresh_heals_after_one_lost_round():
    # path_trap(3) mirrored: the long chain is rooted at robot 0, which also makes the first improvement
    problem = problem_from_json({
        "format": "coalition-problem/1",
        "robots": [{"id": 0, "tasks": [0, 1], "k": 3}, {"id": 1, "tasks": [0, 1], "k": 1},
                   {"id": 2, "tasks": [0, 1], "k": 1}],
        "tasks": [{"id": 0, "utility": {"kind": "size_table", "table": [0.0, 1.0, 2.0, 3.0]}},
                  {"id": 1, "utility": {"kind": "size_table", "table": [0.0, 0.0, 0.0, 30.0]}}],
        "comm": [[0, 1], [1, 2]], "initial": {"1": 0, "2": 0}})
    ks = problem.ks(1)
    refresh = int(ks.max()) + 2
    net = DropRounds(problem.neighbors, {1})  # everything sent in the 2nd round is lost
    robots, net, _ = drive(problem, ks, 12 * refresh, refresh=refresh, net=net)
    assert net.counters.dropped > 0
    assert component_violation(problem, robots, ks) is None


@settings(max_examples=25, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(odd_problems(max_robots=4, max_k=3), st.integers(0, 3))
def test_lossy_then_healed_bests_monotone_valid_and_agree(problem, seed):
    """Loss, delay and reordering, then healing: every best is valid, exact and monotone
    at every step (checked inside drive), and each component ends on one best."""
    ks = problem.ks(2)
    refresh = int(ks.max()) + 2
    net = MemoryNetwork(problem.neighbors, seed=seed, loss=0.3, max_delay=2, reorder=True)
    robots, net, _ = drive(problem, ks, 12 + 8 * refresh, refresh=refresh, net=net, heal_at=12)
    comps = problem.components
    for c in set(comps.tolist()):
        assert len({robots[i].key for i in np.flatnonzero(comps == c)}) == 1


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
    drive(problem, problem.ks(4), 200)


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


# ---------------------------------------------------------------- (6) determinism

@FAST
@given(odd_problems(), st.sampled_from([0, 2]))
def test_same_inputs_same_result(problem, budget):
    ks = problem.ks(3)

    def strip(res):
        return (res.to_json(problem) | {"wall_s": 0},
                [{k: v for k, v in h.items() if k != "wall_s"} for h in res.history])

    assert strip(run_ks_coal(problem, ks, 300, budget=budget)) == \
        strip(run_ks_coal(problem, ks, 300, budget=budget))
    runs = []
    for _ in range(2):
        net = MemoryNetwork(problem.neighbors, seed=5, loss=0.2, max_delay=1, reorder=True)
        robots, net, _ = drive(problem, ks, 30, refresh=4, net=net)
        runs.append(([rb.best.tolist() for rb in robots], net.counters.as_dict()))
    assert runs[0] == runs[1]


# ---------------------------------------------------------------- (7) odd input

def _p(robots, tasks, comm=None):
    d = {"format": "coalition-problem/1", "robots": robots, "tasks": tasks}
    if comm is not None:
        d["comm"] = comm
    return problem_from_json(d)


ONE = {"kind": "size_table", "table": [0.0, 1.0]}


@pytest.mark.parametrize("problem,want", [
    (_p([{"id": 0, "tasks": []}, {"id": 1, "tasks": []}], []), 0.0),  # zero tasks
    (_p([{"id": 0, "tasks": [0]}], [{"id": 0, "utility": ONE}]), 1.0),  # one robot
    (_p([], [{"id": 0, "utility": ONE}]), 0.0),  # no robots
    (_p([{"id": 0, "tasks": []}, {"id": 1, "tasks": [0]}], [{"id": 0, "utility": ONE}], []),
     1.0),  # a robot with no task, no edges
])
@pytest.mark.parametrize("k", [1, 9])
def test_odd_inputs_do_not_crash(problem, want, k):
    ks = problem.ks(k)
    res = run_ks_coal(problem, ks, rounds=50)
    assert res.converged and res.consensus and res.utility == want
    assert improving_chain(problem, res.assignment, ks) is None


def test_k_zero_is_refused():
    problem = _p([{"id": 0, "tasks": [0]}], [{"id": 0, "utility": ONE}])
    with pytest.raises(ValueError):
        KsCoalRobot(0, problem, TeamUtility(problem), 0, problem.initial)


def test_malformed_chain_is_dropped_not_a_crash():
    problem = _p([{"id": 0, "tasks": [0]}, {"id": 1, "tasks": [0]}], [{"id": 0, "utility": ONE}])
    rb = KsCoalRobot(0, problem, TeamUtility(problem), 2, problem.initial)
    rb.step([])
    pkt = KsPacket(rb.key, rb.best_u, None, ((((7, 3),), 1, 0.0),))
    rb.step([Envelope(1, pkt)])
    assert problem.is_valid(rb.best)


# what msgpack can decode into (use_list=False): the chains a peer can put on the wire
_WIRE_ATOMS = (st.integers(-3, 3) | st.integers(-2**63, 2**64 - 1) | st.floats() | st.booleans() | st.none()
               | st.text(max_size=3) | st.binary(max_size=3))
_WIRE = st.recursive(_WIRE_ATOMS, lambda inner: st.lists(inner, max_size=4).map(tuple),
                     max_leaves=12)


def _bad_shape(chain: Any) -> bool:
    """Refused whatever the robot holds: not (tuple delta, switches left 1..64, finite
    float gain)."""
    return not (type(chain) is tuple and len(chain) == 3 and type(chain[0]) is tuple
                and type(chain[1]) is int and 1 <= chain[1] <= 64
                and type(chain[2]) is float and math.isfinite(chain[2]))


@FAST
@given(st.lists(_WIRE, max_size=6).map(tuple), st.lists(st.booleans(), max_size=6))
def test_any_chains_off_the_wire_are_checked_by_the_robot(junk, valid_at):
    """The codec leaves a coalition packet's chains to the robot (CONSUMER_CHECKED): any
    chains msgpack can carry, mixed with valid ones, decode; the robot grows the valid
    ones, drops and counts the others (a chain equal to one it already extended may be
    dropped uncounted: it adds nothing), and never raises."""

    problem = _flat_two_tasks(3)
    rb = _Counting(0, problem, TeamUtility(problem), 2, problem.initial)
    rb.step([])
    good = ((((1, 0),), 1, 0.0), (((1, 1), (2, 0)), 1, 0.0))
    chains = list(junk)
    for k, v in enumerate(valid_at):
        if v:
            chains.insert(min(k, len(chains)), good[k % 2])
    pkt = CoalitionPacket(run="r", team="swat", step=0, trigger=0, round=1, sender=1, seq=0,
                          key=rb.key, utility=rb.best_u, best=None, chains=tuple(chains))
    got = decode(encode(pkt))
    assert isinstance(got, CoalitionPacket) and repr(got.chains) == repr(pkt.chains)  # (NaN)
    before, grown = rb.rejected, rb.search.grown
    rb.step([Envelope(1, got.ks())])
    assert sum(map(_bad_shape, junk)) <= rb.rejected - before <= len(junk)
    assert rb.search.grown - grown >= len({good[k % 2] for k, v in enumerate(valid_at) if v})
    assert problem.is_valid(rb.best)


class _CountingSearch(ChainSearch):
    """Counts the chains it grows: `grow`, or `grow_last` for a chain's last switch
    (which `receive` calls directly, and `grow` with none left hands on)."""

    grown = 0

    def grow(self, delta: Any, left: int, gain: float, own: int) -> None:
        self.grown += left > 0
        super().grow(delta, left, gain, own)

    def grow_last(self, delta: Any, gain: float, own: int) -> None:
        self.grown += 1
        super().grow_last(delta, gain, own)


def _Counting(index: int, problem: Any, team: TeamUtility, k: int,  # a class once
              initial: np.ndarray) -> KsCoalRobot:
    """A KsCoalRobot whose search counts the chains it grows (`rb.search.grown`)."""
    rb = KsCoalRobot(index, problem, team, k, initial)
    rb.search = _CountingSearch(index, problem, rb.current.evaluator, rb.search.budget)
    rb.search.root(rb.k, rb.round)
    return rb


# chains near well formed on `_flat_two_tasks(3)`: pairs equal to its switches (robots 0-2
# on task 0, 1 or idle), some as lookalikes (1.0 and True equal 1 and hash as 1), others out
# of range; robots out of order or twice; bad budgets and gains
_ROBOTS = st.sampled_from([0, 1, 2, 1, 2, 1.0, True, 3])
_TASKS = st.sampled_from([0, 1, IDLE, 0, 1, 0.0, False, 2])
_NEAR_CHAINS = st.tuples(
    st.lists(st.tuples(_ROBOTS, _TASKS), max_size=3).map(tuple),
    st.sampled_from([1, 1, 1, 2, 3, 0, 65, 1.0, True]),
    st.floats(-2.0, 2.0) | st.sampled_from([math.nan, math.inf, 1]))


@FAST
@given(_NEAR_CHAINS | _NEAR_CHAINS | _WIRE)
@example((((1.0, 0),), 1, 0.5))  # a lookalike switch
@example((((1, False),), 2, 0.5))
@example((((2, 0), (1, 1)), 1, 0.5))  # robots out of order
@example((((1, 0),), 1, 0.5))  # well formed
def test_receive_accepts_what_own_if_well_formed_accepts(chain):
    """`ChainSearch.receive` checks a chain inline (the hot path); the budgeted path checks
    it with `own_if_well_formed`: the same chains must pass. One chain on a fresh robot: it is
    grown iff well formed and not dominated, and counted as rejected iff its head is bad,
    or it is not dominated and its switches are bad."""
    problem = _flat_two_tasks(3)
    rb = _Counting(0, problem, TeamUtility(problem), 2, problem.initial)
    own = own_if_well_formed(chain, problem.switches, 0)
    head = type(chain) is tuple and len(chain) == 3 and not _bad_shape(chain)
    dominated = head and rb.search.seen.get(chain[0], -1) >= chain[1] - 1
    grown, rejected = rb.search.grown, rb.rejected
    rb.search.receive((chain,))
    assert rb.search.grown - grown == int(own != BAD and not dominated)
    assert rb.rejected - rejected == int(not head or (own == BAD and not dominated))


def test_chain_with_incapable_task_is_not_adopted():
    problem = _p([{"id": 0, "tasks": [0]}, {"id": 1, "tasks": []}],
                 [{"id": 0, "utility": {"kind": "size_table", "table": [0.0, 1.0, 3.0]}}],
                 [[0, 1]])
    team = TeamUtility(problem)
    rb = KsCoalRobot(0, problem, team, 2, np.array([0, IDLE]))
    rb.step([])
    # robot 1 cannot do task 0; the claimed gain is the true one of that (invalid) change
    pkt = KsPacket(rb.key, rb.best_u, None, ((((1, 0),), 1, 2.0),))
    rb.step([Envelope(1, pkt)])
    assert problem.is_valid(rb.best)


# ---------------------------------------------------------------- the checker itself

def _naive_improving(problem, assign, ks):
    team = TeamUtility(problem)
    rho0 = team.rho(assign)

    def walk(a, last, left):
        if team.rho(a) > rho0 + EPS:
            return True
        if left == 0:
            return False
        for j in problem.neighbors[last]:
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
    ks = problem.ks(1)
    assert (improving_chain(problem, a, ks) is not None) == _naive_improving(problem, a, ks)


# ---------------------------------------------------------------- budget (bounded work)

def _flat_two_tasks(n: int) -> CoalitionProblem:
    table = [0.0, 1.0, 1.5, 1.75, 1.8, 1.9]
    return problem_from_json({
        "format": "coalition-problem/1",
        "robots": [{"id": i, "tasks": [0, 1]} for i in range(n)],
        "tasks": [{"id": 0, "utility": {"kind": "size_table", "table": table}},
                  {"id": 1, "utility": {"kind": "size_table", "table": table}}]})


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
    problem = _flat_two_tasks(5)
    res = run_ks_coal(problem, np.full(5, 3), rounds=500, budget=2)
    assert res.converged and all(not rb.search.queue for rb in made)


def test_refresh_with_budget_is_refused():
    """Re-flooding every `refresh` rounds can outrun a bounded budget for ever (no round
    with every queue empty, so never certified): the combination is refused."""
    problem = _flat_two_tasks(5)
    with pytest.raises(ValueError, match="refresh and budget"):
        run_ks_coal(problem, np.full(5, 3), rounds=50, budget=2, refresh=5)


def test_budget_extends_each_chain_state_once_per_best(monkeypatch):
    """Under a budget a chain state (delta, switches left) received twice on one best is
    extended once: the second copy is skipped without spending the budget, and the robots
    still converge with drained queues."""
    problem = _flat_two_tasks(5)
    team = TeamUtility(problem)
    net = MemoryNetwork(problem.neighbors)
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
    problem = _flat_two_tasks(5)
    team = TeamUtility(problem)
    net = MemoryNetwork(problem.neighbors)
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
    problem = _p([{"id": 0, "tasks": []}, {"id": 1, "tasks": [0]}],
                 [{"id": 0, "utility": {"kind": "size_table", "table": [0.0, 5.0]}}])
    try:
        res = run_ks_coal(problem, np.ones(2, dtype=int), rounds=20, initial=np.array([0, IDLE]))
    except (ValueError, SwarmError):  # refusing with a clear error is fine
        return
    assert problem.is_valid(res.assignment)
