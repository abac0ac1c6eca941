"""What the KS-COAL property tests share: odd problems (ties, traps, islands), the checks a
robot and its packets must pass after every round, and a driver that runs the robots over
an in-memory network (optionally lossy) checking them."""
from __future__ import annotations

from typing import Any

import numpy as np
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

from swarm.coalition.chains import BaseCache, apply, assignment_key
from swarm.coalition.ks_coal import KsCoalRobot, KsPacket, message_count
from swarm.coalition.ks_search import EPS
from swarm.coalition.kss import _search_root
from swarm.model.problem import CoalitionProblem, problem_from_json
from swarm.model.team import TeamUtility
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
    net = net if net is not None else MemoryNetwork(problem.neighbours)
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

    def __init__(self, neighbours: Any, drop: set[int]) -> None:
        super().__init__(neighbours)
        self.drop = drop

    def advance(self) -> None:
        if self.round in self.drop:
            self.counters.dropped += len(self._outgoing)
            self._outgoing = []
        super().advance()


def problem_of(robots, tasks, comm=None):
    d = {"format": "coalition-problem/1", "robots": robots, "tasks": tasks}
    if comm is not None:
        d["comm"] = comm
    return problem_from_json(d)


ONE = {"kind": "size_table", "table": [0.0, 1.0]}


def flat_two_tasks(n: int) -> CoalitionProblem:
    table = [0.0, 1.0, 1.5, 1.75, 1.8, 1.9]
    return problem_from_json({
        "format": "coalition-problem/1",
        "robots": [{"id": i, "tasks": [0, 1]} for i in range(n)],
        "tasks": [{"id": 0, "utility": {"kind": "size_table", "table": table}},
                  {"id": 1, "utility": {"kind": "size_table", "table": table}}]})
