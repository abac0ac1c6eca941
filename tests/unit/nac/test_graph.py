"""NAC's graph (swarm/nac/graph.py): what its features mean, and that one robot's part of
it equals the team's where they overlap."""
from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from swarm.config import load_scenario
from swarm.episode import snapshot_problem
from swarm.model.problem import IDLE, CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.nac.graph import (
    EDGE_DIM,
    INIT_DIM,
    SIZES,
    STACK,
    TASK_KINDS,
    Features,
    ball,
    local_graph,
    team_graph,
)
from tests.unit.coalition.problems import problems

SETTINGS = settings(max_examples=60, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


@lru_cache(maxsize=1)
def world_problem() -> CoalitionProblem:
    return snapshot_problem(load_scenario("default").scaled(24), 1, 20)


def _f(team: TeamUtility, m: int, members: set[int]) -> float:
    return team.f(m, tuple(sorted(members))) if members else 0.0


def check_features(problem: CoalitionProblem, assign: np.ndarray) -> None:
    """Every edge and vertex feature recomputed from its definition, independently."""
    team = TeamUtility(problem)
    g = team_graph(problem, assign)
    pairs = {(int(i), int(m)) for i, m in np.argwhere(problem.capable[:, :problem.n_tasks])}
    got = {(int(g.robots[r]), int(g.tasks[t])) for r, t in zip(g.edge_robot, g.edge_task)}
    assert got == pairs  # exactly the capable pairs
    assert list(zip(g.edge_robot, g.edge_task)) == sorted(zip(g.edge_robot, g.edge_task))
    assert g.edge_attr.shape == (len(pairs), EDGE_DIM) and g.edge_attr.dtype == np.float32
    assert g.robot_init.shape == (problem.n_robots, INIT_DIM)
    assert g.task_init.shape == (problem.n_tasks, INIT_DIM)
    for e, (r, t) in enumerate(zip(g.edge_robot, g.edge_task)):
        i, m = int(g.robots[r]), int(g.tasks[t])
        current = {j for j in range(problem.n_robots) if assign[j] == m} | {i}
        want = [_f(team, m, current) - _f(team, m, current - {i})]
        capable = [j for j in range(problem.n_robots) if problem.capable[j, m] and j != i]
        capable.sort(key=lambda j: (-_f(team, m, {j}), j))
        for s in range(1, SIZES + 1):
            c = {i, *capable[:s - 1]}
            want.append(_f(team, m, c) - _f(team, m, c - {i}))
        want.append(1.0 if assign[i] == m else 0.0)
        assert np.allclose(g.edge_attr[e], np.float32(want), atol=1e-6)
    for r in range(g.n_robots):
        mine = g.edge_attr[g.edge_robot == r]
        firsts = np.sort(mine[:, 0])[::-1][:STACK]
        assert np.allclose(g.robot_init[r, :len(firsts)], firsts)  # largest first
        assert not g.robot_init[r, len(firsts):STACK].any()  # then zero padding
        assert g.robot_init[r, -1] == len(mine)
        on = mine[mine[:, -1] == 1.0]
        assert np.isclose(g.robot_init[r, STACK:2 * STACK].sum(), on[:, 0].sum())


@SETTINGS
@given(problems(max_robots=6, max_tasks=4))
def test_features_are_what_the_docstring_says_on_random_problems(problem):
    check_features(problem, problem.initial)


def test_features_on_a_world_snapshot_and_its_kinds():
    problem = world_problem()
    check_features(problem, problem.initial)
    g = team_graph(problem)
    kinds = {TASK_KINDS[k] for k in g.task_kind}
    assert kinds == {"explore", "capture_time", "defend"}
    assert set(g.robot_type.tolist()) <= {0, 1}  # scouts and swats


def test_an_assignment_outside_the_capable_sets_is_refused():
    problem = world_problem()
    bad = problem.initial.copy()
    bad[0] = problem.n_tasks  # no such task
    with pytest.raises(ValueError, match="capable"):
        Features(problem, bad)


def _same_where_they_overlap(problem: CoalitionProblem, robot: int, layers: int) -> None:
    full = team_graph(problem)
    local = local_graph(problem, robot, layers)
    assert robot in local.robots
    assert set(problem.robots[robot].tasks) <= set(local.tasks.tolist())
    assert np.array_equal(local.robot_init, full.robot_init[local.robots])
    assert np.array_equal(local.task_init, full.task_init[local.tasks])
    assert np.array_equal(local.robot_type, full.robot_type[local.robots])
    assert np.array_equal(local.task_kind, full.task_kind[local.tasks])
    edges = {(int(full.robots[r]), int(full.tasks[t])): full.edge_attr[e]
             for e, (r, t) in enumerate(zip(full.edge_robot, full.edge_task))}
    for e, (r, t) in enumerate(zip(local.edge_robot, local.edge_task)):
        assert np.array_equal(local.edge_attr[e], edges[(int(local.robots[r]),
                                                         int(local.tasks[t]))])
    # every edge of the team graph between two vertices of the ball is in the local graph
    inside = {(i, m) for (i, m) in edges if i in set(local.robots.tolist())
              and m in set(local.tasks.tolist())}
    assert len(inside) == local.n_edges


@SETTINGS
@given(problems(max_robots=7, max_tasks=4), st.integers(0, 6), st.integers(1, 3))
def test_a_robots_local_graph_equals_the_team_graph_where_they_overlap(problem, who, layers):
    _same_where_they_overlap(problem, who % problem.n_robots, layers)


def test_local_graph_on_the_world_snapshot():
    problem = world_problem()
    for robot in (0, problem.n_robots // 2, problem.n_robots - 1):
        _same_where_they_overlap(problem, robot, 2)


def test_ball_holds_every_vertex_within_the_radius_and_no_other():
    problem = world_problem()
    cap = problem.capable[:, :problem.n_tasks]
    for radius in (1, 2, 3):
        robots, tasks = ball(problem, 0, radius)
        # breadth-first distances over the bipartite robot-task graph, independently
        dist_r = {0: 0}
        dist_t: dict[int, int] = {}
        frontier = [("r", 0)]
        while frontier:
            nxt = []
            for kind, v in frontier:
                d = dist_r[v] if kind == "r" else dist_t[v]
                if kind == "r":
                    for m in np.flatnonzero(cap[v]):
                        if int(m) not in dist_t:
                            dist_t[int(m)] = d + 1
                            nxt.append(("t", int(m)))
                else:
                    for j in np.flatnonzero(cap[:, v]):
                        if int(j) not in dist_r:
                            dist_r[int(j)] = d + 1
                            nxt.append(("r", int(j)))
            frontier = nxt
        assert set(robots.tolist()) == {r for r, d in dist_r.items() if d <= radius}
        assert set(tasks.tolist()) == {t for t, d in dist_t.items() if d <= radius}


def test_an_idle_team_has_no_on_task_indicator():
    problem = world_problem()
    idle = np.full(problem.n_robots, IDLE, dtype=np.int64)
    g = team_graph(problem, idle)
    assert not g.edge_attr[:, -1].any() and not g.robot_init[:, STACK:2 * STACK].any()
