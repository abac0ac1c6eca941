"""GreedyNE and FastMaxSum (paper section V.B): guarantees, accounting, determinism."""
from __future__ import annotations

import dataclasses
import itertools
import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from swarm.cli import main
from swarm.coalition.algorithms import names, solve
from swarm.coalition.exact import solve_exact
from swarm.coalition.fast_max_sum import run_fast_max_sum
from swarm.coalition.fms_factor import TaskFactor
from swarm.coalition.greedy_ne import MODES, ArbiterPlan, GreedyNeRobot, run_greedy_ne
from swarm.coalition.kss import EPS as KSS_EPS
from swarm.coalition.kss import _search_root, is_kss
from swarm.coalition.routing import Topology
from swarm.config import load_scenario
from swarm.episode import snapshot_problem
from swarm.errors import SwarmError
from swarm.model.problem import IDLE, CoalitionProblem, problem_from_json, save_problem
from swarm.model.team import TeamUtility
from swarm.model.utility import Probabilistic, SizeTable
from tests.unit.coalition.problems import problems, trap_problem

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _problem(robots: list[list[int]], tables: list[list[float]], comm: list[list[int]] | None,
             initial: dict[str, int] | None = None) -> CoalitionProblem:
    data = {"format": "coalition-problem/1",
            "robots": [{"id": i, "tasks": t} for i, t in enumerate(robots)],
            "tasks": [{"id": m, "utility": {"kind": "size_table", "table": tb}}
                      for m, tb in enumerate(tables)],
            "initial": initial or {}}
    if comm is not None:
        data["comm"] = comm
    return problem_from_json(data)


# ------------------------------------------------------------------ GreedyNE

VARIANTS = [{"mode": mode, "disjoint": disjoint} for mode in MODES for disjoint in (False, True)]


def _nash(problem: CoalitionProblem, assign: np.ndarray) -> bool:
    """Nash-stable by the in-package checker with k = 1: globally where no task is shared
    by two radio components; else, as for KS-COAL (docs/ks_coal.md), per component against
    what that component knows: its own robots as executed, the others where they started
    (kss's own search, restricted to the component's roots)."""
    ones = np.ones(problem.n_robots, dtype=np.int64)
    comps = problem.components
    cap = problem.capable[:, :-1]
    if all(len(set(comps[cap[:, m]].tolist())) <= 1 for m in range(problem.n_tasks)):
        return is_kss(problem, assign, ones)
    team = TeamUtility(problem)
    for c in sorted(set(comps.tolist())):
        view = np.where(comps == c, assign, problem.initial)
        rho0 = team.rho(view)
        for root in np.flatnonzero(comps == c).tolist():
            if _search_root(problem, team, view, rho0, root, 1, KSS_EPS) is not None:
                return False
    return True


def test_greedy_ne_stays_in_the_trap_that_ks2_escapes():
    problem = trap_problem()
    greedy = solve(problem, "greedy_ne")
    assert greedy.converged and greedy.consensus
    assert greedy.utility == 1.0
    assert np.array_equal(greedy.assignment, problem.initial)
    assert solve(problem, "ks", k=2).utility == 5.0


@pytest.mark.parametrize("variant", VARIANTS, ids=str)
@SETTINGS
@given(problem=problems())
def test_greedy_ne_converges_to_a_nash_stable_assignment_and_never_lowers_rho(variant, problem):
    """Converged means Nash-stable (the independent checker with k = 1); rho never goes
    down from one round's executed assignment to the next, and goes up in every round in
    which a robot switched."""
    res = run_greedy_ne(problem, rounds=2000, **variant)
    team = TeamUtility(problem)
    assert res.converged and res.consensus
    assert problem.is_valid(res.assignment)
    assert _nash(problem, res.assignment)
    assert res.utility == pytest.approx(team.rho(res.assignment))
    curve = [team.rho(problem.initial)] + [h["utility"] for h in res.history]
    assert all(b >= a - 1e-12 for a, b in itertools.pairwise(curve))


@pytest.mark.parametrize("variant", VARIANTS, ids=str)
@SETTINGS
@given(problem=problems())
def test_greedy_ne_rounds_with_switches_raise_rho(variant, problem):
    """Round by round (observer): every round in which some robot switched raises rho; with
    `disjoint`, the round's switches touch pairwise disjoint tasks and each raises rho on
    its own, on the coalitions as the round found them."""
    team = TeamUtility(problem)
    before = problem.initial.copy()
    bad: list[tuple[object, ...]] = []

    def watch(r: int, robots: list[GreedyNeRobot]) -> None:
        now = np.array([rb.own_task for rb in robots])
        moved = np.flatnonzero(now != before).tolist()
        if moved and not team.rho(now) > team.rho(before):
            bad.append(("no rise", r))
        if variant["disjoint"]:
            for a, b in itertools.combinations(moved, 2):
                if ({before[a], now[a]} - {IDLE}) & ({before[b], now[b]} - {IDLE}):
                    bad.append(("shared task", r, a, b))
            for a in moved:
                alone = before.copy()
                alone[a] = now[a]
                if not team.rho(alone) > team.rho(before):
                    bad.append(("no rise alone", r, a))
        before[:] = now

    assert run_greedy_ne(problem, rounds=2000, observer=watch, **variant).converged
    assert bad == []


@pytest.mark.parametrize("mode", MODES)
def test_greedy_ne_excludes_robots_that_share_a_task_but_are_not_neighbours(mode):
    """Robots 0 and 2 each gain by joining robot 1 on task 0; both joining would drop
    f from 1 to 0. They are two hops apart, so a neighbour-only lock would let both go:
    the task's arbiter lets one join and evaluates the other on the coalition it leaves."""
    problem = _problem([[0], [0], [0]], [[0.0, 1.0, 10.0, 0.0]], [[0, 1], [1, 2]],
                       initial={"1": 0})
    res = run_greedy_ne(problem, mode=mode)
    assert res.converged
    assert res.utility == 10.0
    assert [h["utility"] for h in res.history][-1] == 10.0
    assert min(h["utility"] for h in res.history) >= 1.0


@pytest.mark.parametrize("mode", MODES)
def test_greedy_ne_is_anytime_and_counts_its_messages(mode):
    problem = _problem([[0, 1]] * 4, [[0.0, 2.0, 3.0], [0.0, 2.0, 3.0]],
                       [[0, 1], [1, 2], [2, 3]])
    capped = run_greedy_ne(problem, rounds=1, mode=mode)
    full = run_greedy_ne(problem, mode=mode)
    assert not capped.converged and full.converged
    assert 0.0 <= capped.utility <= full.utility
    assert full.messages >= full.packets > 0
    again = run_greedy_ne(problem, mode=mode)
    assert (again.messages, again.packets, again.rounds) == (full.messages, full.packets,
                                                             full.rounds)


def test_greedy_ne_switch_between_two_arbiters():
    """Chain 0-1-2-3-4; robot 2, capable of both tasks, is the third (useless) robot on
    task 0 and would add 0.5 to task 1. Per task, task 0's arbiter is robot 1 and task 1's
    robot 3, so its switch needs both (a split switch); per cluster, one arbiter decides."""
    problem = _problem([[0], [0], [0, 1], [1], [1]],
                       [[0.0, 1.0, 2.0, 2.0], [0.0, 3.0, 3.5, 4.0]],
                       [[0, 1], [1, 2], [2, 3], [3, 4]], initial={"0": 0, "1": 0, "2": 0})
    split: list[int] = []

    def watch(r: int, robots: list[GreedyNeRobot]) -> None:
        p = robots[2]._pending
        if p is not None and p.exec_round:
            split.append(r)

    by_task = run_greedy_ne(problem, mode="task", observer=watch)
    by_cluster = run_greedy_ne(problem, mode="cluster")
    assert ArbiterPlan(problem, Topology(problem.neighbours), "task").owner == {(0, 0): 1, (1, 0): 3}
    assert split
    for res in (by_task, by_cluster):
        assert res.converged and res.consensus
        assert res.assignment.tolist() == [0, 0, 1, 1, 1]
        assert _nash(problem, res.assignment)


def _tied(task: int, value: float, cap: float, weight: float,
          other: dict[str, object]) -> CoalitionProblem:
    """Two robots (complete graph). Robot 0 is capable of `task` only (0 or 1) and starts
    there; robot 1 is capable of tasks 0, 1 and 2 and starts on task 2 (utility `other`).
    Tasks 0 and 1 are the same capped sum, robot 0 weighs 0 in it, so for robot 1 joining
    either pays the same, and per task the two are held by different arbiters."""
    tied = {"kind": "weighted_cap", "value": value, "cap": cap, "w": {"0": 0.0, "1": weight}}
    return problem_from_json({
        "format": "coalition-problem/1",
        "robots": [{"id": 0, "tasks": [task]}, {"id": 1, "tasks": [0, 1, 2]}],
        "tasks": [{"id": 0, "utility": tied}, {"id": 1, "utility": tied},
                  {"id": 2, "utility": other}],
        "initial": {"0": task, "1": 2}})


TIED = {  # the two examples hypothesis found, and rho at the end (robot 1 joins a tie)
    "own arbiter": (_tied(1, 3.5, 2.0, 1.25, {"kind": "size_table", "table": [0.0, 1.5]}),
                    3.5 * 1.25 / 2.0 / 3),
    "split": (_tied(0, 1.0, 1.0, 1.0, {"kind": "probabilistic", "value": 1.5,
                                        "p": {"0": 0.0, "1": 0.5}}), 1.0 / 3),
}


@pytest.mark.parametrize("variant", VARIANTS, ids=str)
@pytest.mark.parametrize("case", sorted(TIED))
def test_greedy_ne_a_best_response_tied_with_an_option_held_elsewhere(variant, case):
    """Found by hypothesis (task mode). Robot 1's best response, task 0, ties with task 1,
    held by another arbiter, which is therefore its floor. The robot used to add the two
    tasks' changes of f before dividing by M, the arbiters after, so the rise came out one
    rounding below the floor and the switch was refused on an exact copy. "own arbiter"
    (robot 1 holds tasks 0 and 2): refused in the very round it asked, nothing on air, and
    the run said converged after 1 round, not Nash-stable. "split" (task 0 is robot 0's):
    the two shares fell short of the floor, asked again and again for all 2000 rounds."""
    problem, rho = TIED[case]
    team = TeamUtility(problem)
    robot = GreedyNeRobot(1, problem, team, problem.initial,
                          ArbiterPlan(problem, Topology(problem.neighbours), variant["mode"]))
    gains = dict(robot.gains())
    assert gains[0] == gains[1]  # the tie: robot 1's floor is its best rise
    res = run_greedy_ne(problem, rounds=2000, **variant)
    assert res.converged and res.consensus
    assert res.extra["switches"] == 1 and res.rounds <= 10
    assert _nash(problem, res.assignment)
    assert res.utility == pytest.approx(rho)
    assert res.utility == pytest.approx(team.rho(problem.initial) + gains[0])


@pytest.mark.parametrize("mode", MODES)
def test_greedy_ne_copies_keep_the_newest_news_of_a_robot(mode):
    """Found by a stress run (then shrunk): robot 6 (chain 6-0-11-2-12) switches twice in a
    row, task 2 -> 1 -> 0, and per task the news of the two switches reach a robot from
    two different arbiters in the reverse order. Its copy must keep the newer one (each
    entry says when its switch takes effect), else converged comes with a wrong copy."""
    problem = problem_from_json({
        "format": "coalition-problem/1",
        "robots": [{"id": 0, "tasks": [4]}, {"id": 2, "tasks": [1, 3]},
                   {"id": 6, "tasks": [0, 1, 2]}, {"id": 11, "tasks": [0]},
                   {"id": 12, "tasks": [2]}],
        "tasks": [
            {"id": 0, "utility": {"kind": "weighted_cap", "value": 5.9, "cap": 2.0,
                                  "w": {"6": 0.5, "11": 0.9}}},
            {"id": 1, "utility": {"kind": "probabilistic", "value": 7.1,
                                  "p": {"0": 0.0, "2": 0.8, "6": 0.6, "12": 0.6}}},
            {"id": 2, "utility": {"kind": "weighted_cap", "value": 1.0, "cap": 2.3,
                                  "w": {"0": 0.9, "12": 1.7}}},
            {"id": 3, "utility": {"kind": "size_table", "table": [0.0, 0.9, 2.7, 0.4, 5.3]}},
            {"id": 4, "utility": {"kind": "weighted_cap", "value": 5.8, "cap": 0.3,
                                  "w": {"0": 0.7, "2": 0.5, "11": 0.3, "12": 1.1}}}],
        "comm": [[0, 6], [0, 11], [2, 11], [2, 12]], "initial": {"6": 2}})
    res = run_greedy_ne(problem, rounds=500, mode=mode)
    assert res.converged and res.consensus
    assert _nash(problem, res.assignment)


@pytest.mark.parametrize("mode", MODES)
def test_greedy_ne_per_radio_component(mode):
    """Two radio components, each with its own task, settle on their own (Nash-stable);
    a task shared by two components is settled by each against what it knows."""
    apart = _problem([[0], [0], [1], [1]], [[0.0, 1.0, 1.5], [0.0, 2.0, 2.0]], [[0, 1], [2, 3]])
    shared = _problem([[0], [0], [0, 1], [1]], [[0.0, 1.0, 1.5, 1.6], [0.0, 2.0, 2.0]],
                      [[0, 1], [2, 3]])
    for problem in (apart, shared):
        res = run_greedy_ne(problem, mode=mode)
        assert res.converged and res.consensus
        assert _nash(problem, res.assignment)
    assert run_greedy_ne(apart, mode=mode).assignment[:2].tolist() == [0, 0]


@pytest.mark.parametrize("mode", MODES)
def test_greedy_ne_islands_sharing_a_task_can_end_below_the_start_and_the_result_says_so(mode):
    """As for KS-COAL (docs/baselines.md, GreedyNE, "Limits"): radio islands that share a
    task each count the other's robots where they started, and the executed assignment
    ends below the start (1.0 -> 0.5) while the result says converged; it says why too."""
    problem = _problem([[0, 1], [0, 1]], [[0.0, 2.0], [0.0, 1.0]], [],
                       initial={"0": 0, "1": 0})
    res = run_greedy_ne(problem, rounds=20, mode=mode)
    assert res.converged and res.utility < TeamUtility(problem).rho(problem.initial)
    assert res.extra["below_start"] and res.extra["islands_share_tasks"]
    assert res.extra["islands"] == 2


@pytest.fixture(scope="module")
def snapshot() -> CoalitionProblem:
    """The static bench's first snapshot: default scene, seed 1, step 30 (~2 s to build)."""
    return snapshot_problem(load_scenario("default"), 1, 30)


@pytest.mark.parametrize("start", ["previous", "idle"])
def test_greedy_ne_on_a_snapshot_is_nash_stable_within_the_bench_rounds(snapshot, start):
    problem = snapshot if start == "previous" else dataclasses.replace(
        snapshot, initial=np.full(snapshot.n_robots, IDLE))
    res = solve(problem, "greedy_ne", rounds=20)
    assert res.converged and res.consensus and res.rounds <= 20
    assert _nash(problem, res.assignment)
    assert res.utility > TeamUtility(problem).rho(problem.initial)
    by_task = run_greedy_ne(problem, rounds=200, mode="task")
    assert by_task.converged and _nash(problem, by_task.assignment)


# ------------------------------------------------------------------ FastMaxSum

@SETTINGS
@given(problems(), st.booleans())
def test_fast_max_sum_returns_a_valid_assignment(problem, approximate):
    res = run_fast_max_sum(problem, rounds=30, exact_scope=0 if approximate else 10)
    assert problem.is_valid(res.assignment)
    assert res.utility >= 0.0
    assert res.utility == pytest.approx(TeamUtility(problem).rho(res.assignment))
    assert res.messages >= 0 and res.packets >= 0


def test_fast_max_sum_finds_the_optimum_of_independent_tasks():
    """Disjoint capable sets, every capable robot adds value: everyone joins."""
    problem = _problem([[0], [0], [1], [2]],
                       [[0.0, 1.0, 3.0], [0.0, 2.0], [0.0, 4.0]],
                       [[0, 1], [1, 2], [2, 3]])
    res = run_fast_max_sum(problem, rounds=20, damping=0.0)  # undamped: a fixed point
    assert res.converged
    assert res.assignment.tolist() == [0, 0, 1, 2]
    assert res.utility == pytest.approx(solve_exact(problem)[1])
    damped = solve(problem, "fast_max_sum", rounds=20)  # as `solve` runs it (damping 0.5)
    assert damped.assignment.tolist() == [0, 0, 1, 2] and damped.extra["damping"] == 0.5


def test_fast_max_sum_splits_two_robots_over_two_tasks():
    """Either task needs one robot; the optimum puts one robot on each."""
    problem = _problem([[0, 1], [0, 1], [1]], [[0.0, 5.0, 5.0], [0.0, 3.0, 3.0]],
                       [[0, 1], [1, 2]])
    res = solve(problem, "fast_max_sum", rounds=20)
    assert res.utility == pytest.approx(solve_exact(problem)[1])
    assert res.converged


def test_fast_max_sum_counts_network_messages_deterministically():
    problem = _problem([[0, 1]] * 4, [[0.0, 2.0, 3.0], [0.0, 2.0, 3.0]],
                       [[0, 1], [1, 2], [2, 3]])
    a = solve(problem, "fast_max_sum", rounds=20, seed=5)
    b = solve(problem, "fast_max_sum", rounds=20, seed=5)
    assert a.messages > 0 and a.packets > 0 and a.extra["transmissions"] > 0
    assert a.to_json(problem) | {"wall_s": 0} == b.to_json(problem) | {"wall_s": 0}


def test_fast_max_sum_messages_to_a_factor_on_the_same_robot_are_free():
    """Robot i alone is capable of task i, so hosts its own factor: nothing goes on air."""
    problem = _problem([[0], [1], [2]], [[0.0, 1.0], [0.0, 2.0], [0.0, 0.5]], [[0, 1], [1, 2]])
    res = run_fast_max_sum(problem)
    assert res.converged
    assert res.messages == res.packets == 0
    assert res.assignment.tolist() == [0, 1, 2]


def test_exact_factor_messages_match_brute_force():
    rng = np.random.default_rng(0)
    scope = np.arange(5)
    for utility in (SizeTable((0.0, 4.0, 5.0, 1.0)), Probabilistic(3.0, rng.uniform(0, 1, 5))):
        delta = -rng.uniform(0.0, 3.0, 5)
        got = TaskFactor(0, scope, utility).messages(delta)
        for i in range(5):
            others = [j for j in range(5) if j != i]
            subsets = [list(c) for k in range(5) for c in itertools.combinations(others, k)]
            with_i = max(utility.value(np.array(sorted(a + [i]))) + delta[a].sum()
                         for a in subsets)
            without = max(utility.value(np.array(a, dtype=np.int64)) + delta[a].sum()
                          for a in subsets)
            assert got[i] == pytest.approx(with_i - without)


# ------------------------------------------------------------------ registry

def test_registry_names():
    assert {"greedy_ne", "fast_max_sum"} <= set(names())
    assert set(names(learned=True)) == {"nac", "nack", "nacinit", "hgan", "rl"}


def test_an_unknown_algorithm_is_a_clear_error():
    with pytest.raises(SwarmError, match="unknown algorithm 'ppo'"):
        solve(trap_problem(), "ppo")


@pytest.mark.parametrize("algo", ["greedy_ne", "fast_max_sum"])
def test_cli_solves_with_the_baselines(tmp_path, capsys, algo):
    path = tmp_path / "trap.json"
    save_problem(trap_problem(), path)
    assert main(["solve", str(path), "--algo", algo, "--rounds", "20", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"assignment", "utility", "messages", "packets", "rounds", "converged"} <= set(out)
    assert out["algo"] == algo and set(out["assignment"]) == {"0", "1"}
