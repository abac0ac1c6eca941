"""The labelled heterogeneous graph NAC reads (paper section III.C), in numpy only.

Vertices are the problem's robots (typed scout / swat / target / other) and tasks (typed by
utility kind); an edge joins robot i and task m when i is capable of m. Two encodings of
the same graph feed the network's two branches:

- HGAN-K: vertices carry the one-hot of their type; edge (i, m) carries the marginal-utility
  vector ``f(C) - f(C minus i)`` over a fixed family of coalitions C holding i (`MARGINALS`):
    0. C = i with the current coalition of m (under the assignment the graph is built for);
    1..P. C = i with the s - 1 other robots capable of m that are best alone (largest
       f({j}), ties by index), s = 1..P (P = `SIZES`);
  followed by one indicator: 1 if i is on m in that assignment.
- HGAN-Init: edges carry no attribute (zeros); a robot vertex carries the first marginal
  (current coalition) of each of its capable tasks, largest first, zero-padded to `STACK`,
  with its indicator-weighted twin (the marginal of the task it is on, in the slot of that
  task) and its number of capable tasks; a task vertex carries the same over its capable
  robots. This is the paper's "stacking of the marginal utilities over all possible tasks",
  made fixed-size by sorting and padding.

The features of a vertex or edge depend only on the problem and the assignment (not on
which part of the graph is built), so the graph one robot builds of its neighbourhood
(`local_graph`) equals the team's (`team_graph`) wherever they overlap, and a network of L
layers gives a robot the same outputs on its ball of L + 1 hops as on the team graph.
Idle has no vertex: it is scored by the Init head from the robot's own embedding.
docs/nac.md says why these features and what the network does with them.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarm.model.problem import CoalitionProblem
from swarm.model.team import TeamUtility

ROBOT_TYPES = ("scout", "swat", "target", "other")
# every utility kind the package defines, then a bucket for kinds registered by users
TASK_KINDS = ("explore", "capture_time", "capture", "defend", "size_table", "weighted_cap",
              "probabilistic", "other")
SIZES = 4  # P: coalitions of the best-alone robots of sizes 1..P
EDGE_DIM = 1 + SIZES + 1  # current coalition, sizes 1..P, on-task indicator
STACK = 8  # stacked marginals per vertex in HGAN-Init (largest first, zero-padded)
INIT_DIM = 2 * STACK + 1  # marginals, indicator-weighted marginals, degree
MARGINALS = ("current",) + tuple(f"best_{s}" for s in range(1, SIZES + 1)) + ("on_task",)


@dataclass(frozen=True)
class NacGraph:
    """One heterogeneous graph, vertices numbered from 0 per type.

    `robots` / `tasks` map the vertices back to problem indices; edges are sorted by
    (robot vertex, task vertex)."""

    robots: np.ndarray  # (R,) problem robot index of each robot vertex
    tasks: np.ndarray  # (T,) problem task index of each task vertex
    robot_type: np.ndarray  # (R,) index into ROBOT_TYPES
    task_kind: np.ndarray  # (T,) index into TASK_KINDS
    edge_robot: np.ndarray  # (E,) robot vertex of each edge
    edge_task: np.ndarray  # (E,) task vertex of each edge
    edge_attr: np.ndarray  # (E, EDGE_DIM) float32: HGAN-K's marginal vectors
    robot_init: np.ndarray  # (R, INIT_DIM) float32: HGAN-Init's robot vertices
    task_init: np.ndarray  # (T, INIT_DIM) float32: HGAN-Init's task vertices

    @property
    def n_robots(self) -> int:
        return len(self.robots)

    @property
    def n_tasks(self) -> int:
        return len(self.tasks)

    @property
    def n_edges(self) -> int:
        return len(self.edge_robot)

    def robot_onehot(self) -> np.ndarray:
        return np.eye(len(ROBOT_TYPES), dtype=np.float32)[self.robot_type]

    def task_onehot(self) -> np.ndarray:
        return np.eye(len(TASK_KINDS), dtype=np.float32)[self.task_kind]


class Features:
    """Every edge's marginal vector and every vertex's stack, for one problem and assignment,
    computed once (team-wide) and cut to any set of vertices."""

    def __init__(self, problem: CoalitionProblem, assign: np.ndarray,
                 team: TeamUtility | None = None) -> None:
        self.problem = problem
        self.team = team = team or TeamUtility(problem)
        a = np.asarray(assign, dtype=np.int64)
        if not problem.is_valid(a):
            raise ValueError("the assignment puts a robot on a task outside its capable set")
        self.assign = a
        coalitions = team.coalitions(a)
        cap = problem.capable[:, :problem.n_tasks]
        self.pairs: list[tuple[int, int]] = [(int(i), int(m)) for i, m in np.argwhere(cap)]
        self.index = {p: e for e, p in enumerate(self.pairs)}
        attr = np.zeros((len(self.pairs), EDGE_DIM), dtype=np.float64)
        capable_of = [np.flatnonzero(cap[:, m]).tolist() for m in range(problem.n_tasks)]
        for m in range(problem.n_tasks):
            alone = {j: team.f(m, (j,)) for j in capable_of[m]}
            ranked = sorted(capable_of[m], key=lambda j: (-alone[j], j))
            current = set(coalitions[m])
            for i in capable_of[m]:
                row = attr[self.index[(i, m)]]
                row[0] = _marginal(team, m, current | {i}, i)
                others = [j for j in ranked if j != i]
                for s in range(1, SIZES + 1):
                    row[s] = _marginal(team, m, {i, *others[:s - 1]}, i)
                row[EDGE_DIM - 1] = 1.0 if a[i] == m else 0.0
        self.edge_attr = attr.astype(np.float32)
        self.robot_init = np.zeros((problem.n_robots, INIT_DIM), dtype=np.float32)
        self.task_init = np.zeros((problem.n_tasks, INIT_DIM), dtype=np.float32)
        by_robot: list[list[int]] = [[] for _ in range(problem.n_robots)]
        by_task: list[list[int]] = [[] for _ in range(problem.n_tasks)]
        for e, (i, m) in enumerate(self.pairs):
            by_robot[i].append(e)
            by_task[m].append(e)
        for i, edges in enumerate(by_robot):
            self.robot_init[i] = _stack(attr, edges)
        for m, edges in enumerate(by_task):
            self.task_init[m] = _stack(attr, edges)
        self.robot_type = np.array([_robot_type(r.team) for r in problem.robots], dtype=np.int64)
        self.task_kind = np.array([_task_kind(t.kind) for t in problem.tasks], dtype=np.int64)

    def graph(self, robots: np.ndarray, tasks: np.ndarray) -> NacGraph:
        """The subgraph on these robot and task vertices (problem indices, kept in order)."""
        robots = np.asarray(robots, dtype=np.int64)
        tasks = np.asarray(tasks, dtype=np.int64)
        rpos = {int(r): k for k, r in enumerate(robots)}
        tpos = {int(t): k for k, t in enumerate(tasks)}
        edges = [(rpos[i], tpos[m], e) for e, (i, m) in enumerate(self.pairs)
                 if i in rpos and m in tpos]
        edges.sort()
        er = np.array([x[0] for x in edges], dtype=np.int64)
        et = np.array([x[1] for x in edges], dtype=np.int64)
        ids = np.array([x[2] for x in edges], dtype=np.int64)
        return NacGraph(robots, tasks, self.robot_type[robots], self.task_kind[tasks], er, et,
                        self.edge_attr[ids].reshape(len(ids), EDGE_DIM),
                        self.robot_init[robots], self.task_init[tasks])


def team_graph(problem: CoalitionProblem, assign: np.ndarray | None = None,
               team: TeamUtility | None = None) -> NacGraph:
    """The whole problem's graph for `assign` (default: the problem's initial assignment)."""
    a = problem.initial if assign is None else assign
    f = Features(problem, a, team)
    return f.graph(np.arange(problem.n_robots), np.arange(problem.n_tasks))


def ball(problem: CoalitionProblem, robot: int, radius: int) -> tuple[np.ndarray, np.ndarray]:
    """Robots and tasks within `radius` robot-task hops of robot `robot` (sorted).

    A vertex's output after L rounds of robot <-> task message passing depends on the
    vertices within L hops of it (attention normalises over a vertex's own neighbours, all
    of which are one hop closer), so a robot's K output needs radius L and the scores of
    its task edges, read from its tasks' outputs, radius L + 1 (`local_graph`)."""
    cap = problem.capable[:, :problem.n_tasks]
    robots: set[int] = {robot}
    tasks: set[int] = set()
    frontier_r: set[int] = {robot}
    frontier_t: set[int] = set()
    for hop in range(radius):
        if hop % 2 == 0:
            frontier_t = {int(m) for r in frontier_r for m in problem.robots[r].tasks} - tasks
            tasks |= frontier_t
        else:
            frontier_r = {int(j) for m in frontier_t for j in np.flatnonzero(cap[:, m])} - robots
            robots |= frontier_r
    return np.array(sorted(robots), dtype=np.int64), np.array(sorted(tasks), dtype=np.int64)


def local_graph(problem: CoalitionProblem, robot: int, layers: int,
                assign: np.ndarray | None = None, features: Features | None = None) -> NacGraph:
    """What robot `robot` needs of the graph for its own outputs from a network of `layers`
    layers: its `ball` of radius `layers` + 1."""
    f = features or Features(problem, problem.initial if assign is None else assign)
    robots, tasks = ball(problem, robot, layers + 1)
    return f.graph(robots, tasks)


def _marginal(team: TeamUtility, m: int, members: set[int], i: int) -> float:
    with_i = tuple(sorted(members))
    without = tuple(j for j in with_i if j != i)
    return team.f(m, with_i) - (team.f(m, without) if without else 0.0)


def _stack(attr: np.ndarray, edges: list[int]) -> np.ndarray:
    """HGAN-Init's vertex vector from the vertex's edges: their current-coalition marginals
    (largest first), the same masked by the on-task indicator, and the degree."""
    out = np.zeros(INIT_DIM, dtype=np.float64)
    if edges:
        rows = attr[edges]
        order = np.lexsort((np.arange(len(edges)), -rows[:, 0]))[:STACK]
        out[:len(order)] = rows[order, 0]
        out[STACK:STACK + len(order)] = rows[order, 0] * rows[order, EDGE_DIM - 1]
    out[-1] = float(len(edges))
    return out


def _robot_type(team: str | None) -> int:
    return ROBOT_TYPES.index(team) if team in ROBOT_TYPES else ROBOT_TYPES.index("other")


def _task_kind(kind: str) -> int:
    return TASK_KINDS.index(kind) if kind in TASK_KINDS else TASK_KINDS.index("other")


__all__ = ["EDGE_DIM", "INIT_DIM", "MARGINALS", "ROBOT_TYPES", "TASK_KINDS", "Features",
           "NacGraph", "ball", "local_graph", "team_graph"]
