"""Random small coalition problems (generic utility kinds) for property tests."""
from __future__ import annotations

from typing import Any

from hypothesis import strategies as st

from swarm.model.problem import CoalitionProblem, problem_from_json


@st.composite
def utility_specs(draw: Any, n_robots: int) -> dict[str, Any]:
    kind = draw(st.sampled_from(["probabilistic", "size_table", "weighted_cap"]))
    ids = [str(i) for i in range(n_robots)]
    val = draw(st.floats(0.5, 10.0))
    if kind == "probabilistic":
        p = {i: draw(st.floats(0.0, 1.0)) for i in ids if draw(st.booleans())}
        return {"kind": kind, "value": val, "p": p}
    if kind == "size_table":
        rest = draw(st.lists(st.floats(0.0, 10.0), min_size=1, max_size=4))
        return {"kind": kind, "table": [0.0] + rest}
    w = {i: draw(st.floats(0.0, 2.0)) for i in ids if draw(st.booleans())}
    return {"kind": kind, "value": val, "cap": draw(st.floats(0.2, 3.0)), "w": w}


@st.composite
def connected_edges(draw: Any, n: int) -> list[list[int]] | None:
    """None (complete graph) or a random spanning tree plus random extra edges."""
    if n < 2 or draw(st.booleans()):
        return None
    edges = {(draw(st.integers(0, i - 1)), i) for i in range(1, n)}
    for _ in range(draw(st.integers(0, n))):
        a, b = draw(st.integers(0, n - 1)), draw(st.integers(0, n - 1))
        if a != b:
            edges.add((min(a, b), max(a, b)))
    return [list(e) for e in sorted(edges)]


def robot_specs(draw: Any, n: int, m: int, max_k: int,
                min_tasks: int) -> tuple[list[dict[str, Any]], dict[str, int]]:
    """n robot entries (capable sets of at least `min_tasks` of m tasks, k in 1..max_k) and
    an `initial` map drawn from their options (idle included)."""
    robots, initial = [], {}
    for i in range(n):
        cap = draw(st.lists(st.integers(0, m - 1), min_size=min_tasks, max_size=m,
                            unique=True)) if m else []
        robots.append({"id": i, "tasks": cap, "k": draw(st.integers(1, max_k))})
        choice = draw(st.sampled_from(cap + [-1]))
        if choice >= 0:
            initial[str(i)] = choice
    return robots, initial


@st.composite
def problems(draw: Any, max_robots: int = 5, max_tasks: int = 3, max_k: int = 3,
             complete: bool | None = None) -> CoalitionProblem:
    n = draw(st.integers(2, max_robots))
    m = draw(st.integers(1, max_tasks))
    tasks = [{"id": t, "utility": draw(utility_specs(n))} for t in range(m)]
    robots, initial = robot_specs(draw, n, m, max_k, min_tasks=1)
    data: dict[str, Any] = {"format": "coalition-problem/1", "robots": robots, "tasks": tasks,
                            "initial": initial}
    edges = None if complete else draw(connected_edges(n))
    if complete is False and edges is None and n >= 2:
        edges = [[i - 1, i] for i in range(1, n)]
    if edges is not None:
        data["comm"] = edges
    return problem_from_json(data)


def trap_problem() -> CoalitionProblem:
    """Both robots on task 0 is Nash-stable (rho 1.0); both moving to task 1 gives 5.0.

    Task 1 pays only for a pair, so no single switch helps, but a chain of two does.
    """
    return problem_from_json({
        "format": "coalition-problem/1",
        "robots": [{"id": 0, "tasks": [0, 1]}, {"id": 1, "tasks": [0, 1]}],
        "tasks": [{"id": 0, "utility": {"kind": "size_table", "table": [0.0, 1.0, 2.0]}},
                  {"id": 1, "utility": {"kind": "size_table", "table": [0.0, 0.0, 10.0]}}],
        "comm": [[0, 1]],
        "initial": {"0": 0, "1": 0}})
