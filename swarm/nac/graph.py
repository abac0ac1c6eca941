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

HGAN-K's robot vertices also carry `ROBOT_K` (what says how long a chain a robot may
need): its regret, the best current-coalition marginal among its options (idle's is 0)
minus that of the task it is on, and its communication degree over `DEGREE_SCALE`.
docs/nac.md says why these features and what the network does with them.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from swarm.model.problem import CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.model.utility import Utility, batch_values_many

ROBOT_TYPES = ("scout", "swat", "target", "other")
# every utility kind the package defines, then a bucket for kinds registered by users
TASK_KINDS = ("explore", "capture_time", "capture", "defend", "size_table", "weighted_cap",
              "probabilistic", "other")
SIZES = 4  # P: coalitions of the best-alone robots of sizes 1..P
EDGE_DIM = 1 + SIZES + 1  # current coalition, sizes 1..P, on-task indicator
STACK = 8  # stacked marginals per vertex in HGAN-Init (largest first, zero-padded)
INIT_DIM = 2 * STACK + 1  # marginals, indicator-weighted marginals, degree
_TOP = np.arange(1, SIZES + 1)[:, None]  # k of the base sets top_k
# s of the marginal families that need a second utility call (0: the current coalition)
_FAMILY = np.array([0, *range(2, SIZES + 1)])[:, None]
ROBOT_K = ("regret", "degree")  # HGAN-K's robot features beside the type one-hot
DEGREE_SCALE = 10.0  # a robot's radio neighbours enter as their count over this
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
    robot_k: np.ndarray  # (R, len(ROBOT_K)) float32: HGAN-K's robot features (`ROBOT_K`)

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

    def robot_k_input(self) -> np.ndarray:
        """(R, len(ROBOT_TYPES) + len(ROBOT_K)) float32: HGAN-K's robot vertex input."""
        return np.concatenate([self.robot_onehot(),
                               np.asarray(self.robot_k, dtype=np.float32).reshape(
                                   self.n_robots, len(ROBOT_K))], axis=1)

    def task_onehot(self) -> np.ndarray:
        return np.eye(len(TASK_KINDS), dtype=np.float32)[self.task_kind]


class Features:
    """Every edge's marginal vector and every vertex's stack, for one problem and assignment,
    computed once (team-wide) and cut to any set of vertices."""

    def __init__(self, problem: CoalitionProblem, assign: np.ndarray,
                 team: TeamUtility | None = None) -> None:
        self.problem = problem
        self.team = team or TeamUtility(problem)
        a = np.asarray(assign, dtype=np.int64)
        if not problem.is_valid(a):
            raise ValueError("the assignment puts a robot on a task outside its capable set")
        self.assign = a
        cap = problem.capable[:, :problem.n_tasks]
        pair_robot, pair_task = np.nonzero(cap)  # sorted by (robot, task)
        self.pair_robot = pair_robot.astype(np.int64)
        self.pair_task = pair_task.astype(np.int64)
        attr = np.zeros((len(pair_robot), EDGE_DIM), dtype=np.float64)
        by_task = np.argsort(self.pair_task, kind="stable")  # edges by task, then robot
        ends = np.cumsum(np.bincount(self.pair_task, minlength=problem.n_tasks)).tolist()
        runs = [(m, by_task[start:end]) for m, (start, end)
                in enumerate(zip([0, *ends[:-1]], ends, strict=True)) if end > start]
        # per task, the robots capable of it (sorted) and which of them are on it
        pools = [self.pair_robot[edges] for _, edges in runs]
        marginals = _task_marginals([(problem.tasks[m].utility, pool, a[pool] == m)
                                     for (m, _), pool in zip(runs, pools, strict=True)])
        for (_, edges), rows in zip(runs, marginals, strict=True):
            attr[edges, :EDGE_DIM - 1] = rows
        attr[:, EDGE_DIM - 1] = (a[self.pair_robot] == self.pair_task).astype(np.float64)
        self.edge_attr = attr.astype(np.float32)
        self.robot_init = _stacks(attr, self.pair_robot, problem.n_robots)
        self.task_init = _stacks(attr, self.pair_task, problem.n_tasks)
        self.robot_type = np.array([_robot_type(r.team) for r in problem.robots], dtype=np.int64)
        self.robot_k = _robot_k(problem, attr, self.pair_robot)
        self.task_kind = np.array([_task_kind(t.kind) for t in problem.tasks], dtype=np.int64)

    @property
    def pairs(self) -> list[tuple[int, int]]:
        """(robot, task) of every edge, in edge order."""
        return list(zip(self.pair_robot.tolist(), self.pair_task.tolist(), strict=True))

    def graph(self, robots: np.ndarray, tasks: np.ndarray) -> NacGraph:
        """The subgraph on these robot and task vertices (problem indices, kept in order)."""
        robots = np.asarray(robots, dtype=np.int64)
        tasks = np.asarray(tasks, dtype=np.int64)
        rpos = np.full(self.problem.n_robots, -1, dtype=np.int64)
        rpos[robots] = np.arange(len(robots))
        tpos = np.full(self.problem.n_tasks, -1, dtype=np.int64)
        tpos[tasks] = np.arange(len(tasks))
        er, et = rpos[self.pair_robot], tpos[self.pair_task]
        ids = np.flatnonzero((er >= 0) & (et >= 0))
        ids = ids[np.lexsort((et[ids], er[ids]))]
        return NacGraph(robots, tasks, self.robot_type[robots], self.task_kind[tasks],
                        er[ids], et[ids], self.edge_attr[ids].reshape(len(ids), EDGE_DIM),
                        self.robot_init[robots], self.task_init[tasks], self.robot_k[robots])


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


def _task_marginals(tasks: list[tuple[Utility, np.ndarray, np.ndarray]]) -> list[np.ndarray]:
    """Per (utility, pool, on) of `tasks`: (len(pool), 1 + SIZES), the marginals of
    `MARGINALS` but the indicator, for each robot of `pool` (the robots capable of the task,
    sorted) on that task; `on` marks its current coalition.

    Each marginal of robot i is taken over a base set B: f(B + i) - f(B) when i is not in B,
    f(B) - f(B - i) when it is. The bases are the current coalition and the sets `top_k` of
    the k robots best alone (ties by index): for "i with the s - 1 best others" B is `top_s`
    when i is among the s - 1 best, else `top_(s-1)` (for s = 1 that is f({i}), the robot
    alone). So a task takes two vectorised evaluations: the robots alone, then the bases
    and each robot's toggle of its base; each is made for every task at once
    (`batch_values_many`)."""
    alone = batch_values_many([(u, pool, _eye(len(pool))) for u, pool, _ in tasks])
    plans = []  # per task of more than one robot: (its index, base_of, base, the masks)
    for j, ((_, pool, on), f_alone) in enumerate(zip(tasks, alone, strict=True)):
        n = len(pool)
        if n == 1:  # every coalition of the task holding the robot is the robot alone
            continue
        rank = np.empty(n, dtype=np.int64)
        rank[np.argsort(-f_alone, kind="stable")] = _diagonal(n)
        bases = np.concatenate([on[None, :], rank[None, :] < _TOP])  # on, top_1 .. top_SIZES
        # robot i's base (a row of `bases`) in the families current, s = 2 .. SIZES
        base_of = np.where(rank[None, :] < _FAMILY - 1, _FAMILY, _FAMILY - 1)
        base_of[0] = 0
        base = bases[base_of]  # (SIZES, n, n)
        plans.append((j, base_of, base, np.concatenate([bases, (base ^ _eye(n)).reshape(-1, n)])))
    values = batch_values_many([(tasks[j][0], tasks[j][1], masks) for j, _, _, masks in plans])
    out = [np.repeat(f[:, None], 1 + SIZES, axis=1) for f in alone]  # the lone robots' rows
    for (j, base_of, base, _), v in zip(plans, values, strict=True):
        n = len(tasks[j][1])
        f_base = v[:1 + SIZES][base_of]
        f_toggled = v[1 + SIZES:].reshape(base_of.shape)
        inside = base[:, _diagonal(n), _diagonal(n)]
        gain = np.where(inside, f_base - f_toggled, f_toggled - f_base)
        out[j] = np.concatenate([gain[:1], alone[j][None, :], gain[1:]]).T
    return out


@functools.cache
def _eye(n: int) -> np.ndarray:
    eye = np.eye(n, dtype=bool)
    eye.flags.writeable = False
    return eye


@functools.cache
def _diagonal(n: int) -> np.ndarray:
    out = np.arange(n)
    out.flags.writeable = False
    return out


def _stacks(attr: np.ndarray, vertex: np.ndarray, n: int) -> np.ndarray:
    """(n, INIT_DIM) float32, HGAN-Init's vector of each vertex from its edges (`vertex[e]`
    is edge e's vertex): their current-coalition marginals, largest first (ties by edge
    order), the same masked by the on-task indicator, and the degree."""
    out = np.zeros((n, INIT_DIM), dtype=np.float64)
    e = len(vertex)
    order = np.lexsort((np.arange(e), -attr[:, 0], vertex))  # by vertex, then largest
    degree = np.bincount(vertex, minlength=n)
    first = np.concatenate([[0], np.cumsum(degree)[:-1]])
    slot = np.arange(e) - first[vertex[order]]
    keep = slot < STACK
    v, s, rows = vertex[order][keep], slot[keep], attr[order][keep]
    out[v, s] = rows[:, 0]
    out[v, STACK + s] = rows[:, 0] * rows[:, EDGE_DIM - 1]
    out[:, -1] = degree
    return out.astype(np.float32)


def _robot_k(problem: CoalitionProblem, attr: np.ndarray, pair_robot: np.ndarray) -> np.ndarray:
    """(R, len(ROBOT_K)) float32: each robot's regret and scaled communication degree."""
    n = problem.n_robots
    best = np.zeros(n, dtype=np.float64)  # idle's marginal
    np.maximum.at(best, pair_robot, attr[:, 0])
    current = np.zeros(n, dtype=np.float64)
    on = attr[:, EDGE_DIM - 1] > 0
    current[pair_robot[on]] = attr[on, 0]
    degree = np.array([len(ns) for ns in problem.neighbours], dtype=np.float64)
    return np.stack([best - current, degree / DEGREE_SCALE], axis=1).astype(np.float32)


def _robot_type(team: str | None) -> int:
    return ROBOT_TYPES.index(team) if team in ROBOT_TYPES else ROBOT_TYPES.index("other")


def _task_kind(kind: str) -> int:
    return TASK_KINDS.index(kind) if kind in TASK_KINDS else TASK_KINDS.index("other")


__all__ = ["DEGREE_SCALE", "EDGE_DIM", "INIT_DIM", "MARGINALS", "ROBOT_K", "ROBOT_TYPES", "TASK_KINDS", "Features",
           "NacGraph", "ball", "local_graph", "team_graph"]
