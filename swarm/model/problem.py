"""The coalition problem F = (R, Omega, f, K) (paper eq. 1) and its JSON file format.

Format `coalition-problem/1` is fixed in docs/ks_coal.md. Internally robots and tasks are
addressed by their *index* (position in the file); ids are only for input and output.
An assignment is an int array over robot indices holding a task index or IDLE (-1).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from swarm.errors import ProblemError
from swarm.model.utility import RobotTable, Utility, parse_utility
from swarm.model.validate import (
    as_dict,
    as_float,
    as_int,
    as_list,
    as_point,
    as_str,
    need,
    reject_unknown,
    robot_key,
)

FORMAT = "coalition-problem/1"
IDLE = -1
ROBOT_TYPES = ("scout", "swat", "target")  # a robot's optional "team" field


@dataclass(frozen=True)
class Robot:
    id: int
    tasks: tuple[int, ...]  # capable set Omega_i as task *indices*
    k: int | None = None
    team: str | None = None
    pose: tuple[float, float, float] | None = None  # x m, y m, heading rad
    speed: float | None = None  # reference speed, m/s


@dataclass(frozen=True)
class Task:
    id: int
    utility: Utility

    @property
    def kind(self) -> str:
        return self.utility.kind


@dataclass(frozen=True, eq=False)
class CoalitionProblem:
    robots: tuple[Robot, ...]
    tasks: tuple[Task, ...]
    table: RobotTable
    neighbours: tuple[tuple[int, ...], ...]  # robot index -> neighbour indices (sorted)
    complete: bool
    initial: np.ndarray  # (N,) task index or IDLE
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def n_robots(self) -> int:
        return len(self.robots)

    @property
    def n_tasks(self) -> int:
        return len(self.tasks)

    def chain_budgets(self, default: int) -> np.ndarray:
        """Per-robot chain budget k_i: the file's value, else `default`."""
        return np.array([r.k if r.k is not None else default for r in self.robots], dtype=np.int64)

    def options(self, i: int) -> tuple[int, ...]:
        """Switch targets of robot i: its capable tasks and idle."""
        return self.robots[i].tasks + (IDLE,)

    @cached_property
    def components(self) -> np.ndarray:
        """(N,) label of each robot's connected component of the communication graph."""
        labels = np.full(self.n_robots, -1, dtype=np.int64)
        for start in range(self.n_robots):
            if labels[start] >= 0:
                continue
            labels[start] = start
            stack = [start]
            while stack:
                for j in self.neighbours[stack.pop()]:
                    if labels[j] < 0:
                        labels[j] = start
                        stack.append(j)
        return labels

    def edges(self) -> list[tuple[int, int]]:
        return [(i, j) for i, ns in enumerate(self.neighbours) for j in ns if i < j]

    def assignment_to_ids(self, assign: np.ndarray) -> dict[int, int]:
        return {r.id: (IDLE if a == IDLE else self.tasks[a].id)
                for r, a in zip(self.robots, assign.tolist())}

    def is_valid(self, assign: np.ndarray) -> bool:
        """Every robot idle or on a task of its capable set."""
        a = np.asarray(assign)
        if a.shape != (self.n_robots,) or not np.issubdtype(a.dtype, np.integer):
            return False
        if np.any((a < IDLE) | (a >= self.n_tasks)):
            return False
        return bool(self.capable[np.arange(self.n_robots), a].all())

    @cached_property
    def robot_by_id(self) -> dict[int, int]:
        """Robot id -> its index in this problem."""
        return {r.id: i for i, r in enumerate(self.robots)}

    @cached_property
    def task_by_id(self) -> dict[int, int]:
        """Task id -> its index in this problem."""
        return {t.id: j for j, t in enumerate(self.tasks)}

    def executable(self, robot: int, task_id: int) -> int:
        """The index of the task with id `task_id` where robot index `robot` is capable of
        it, else IDLE (for IDLE, a task not in the problem, or one outside its capable set:
        not a task it can execute)."""
        j = self.task_by_id.get(task_id, IDLE)
        return j if self.capable[robot, j] else IDLE

    @cached_property
    def capable(self) -> np.ndarray:
        """(N, M + 1) bool: capable[i, m] for task m; the last column (index -1) is idle."""
        cap = np.zeros((self.n_robots, self.n_tasks + 1), dtype=bool)
        cap[:, -1] = True
        for i, r in enumerate(self.robots):
            cap[i, list(r.tasks)] = True
        return cap

    @cached_property
    def switches(self) -> frozenset[tuple[int, int]]:
        """Every (robot, task) pair a switch may name: a capable task or idle."""
        return frozenset((i, m) for i in range(self.n_robots) for m in self.options(i))


def build_problem(robots: list[Robot], tasks: list[Task], table: RobotTable,
                  edges: list[tuple[int, int]] | None, initial: np.ndarray | None = None,
                  meta: dict[str, Any] | None = None) -> CoalitionProblem:
    """Assemble a problem from robot/task indices (edges as index pairs; None: complete)."""
    n = len(robots)
    if edges is None:
        nbrs = tuple(tuple(j for j in range(n) if j != i) for i in range(n))
    else:
        adj: list[set[int]] = [set() for _ in range(n)]
        for a, b in edges:
            if a != b:
                adj[a].add(b)
                adj[b].add(a)
        nbrs = tuple(tuple(sorted(s)) for s in adj)
    init = np.full(n, IDLE, dtype=np.int64) if initial is None else np.asarray(initial, np.int64)
    return CoalitionProblem(tuple(robots), tuple(tasks), table, nbrs, edges is None, init,
                            dict(meta or {}))


# ---------------------------------------------------------------- loading

def load_problem(path: str | Path) -> CoalitionProblem:
    """Read and validate a problem file; any defect raises ProblemError naming the field."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise ProblemError(str(path), f"cannot read file ({e.strerror})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise ProblemError(str(path), f"not valid JSON (line {e.lineno}: {e.msg})") from None
    return problem_from_json(data)


def problem_from_json(data: Any) -> CoalitionProblem:
    data = as_dict(data, "problem")
    reject_unknown(data, {"format", "robots", "tasks", "comm", "initial", "meta"}, "")
    fmt = need(data, "format", "")
    if fmt != FORMAT:
        raise ProblemError("format", f"must be {FORMAT!r}, got {fmt!r}")
    raw_robots = as_list(need(data, "robots", ""), "robots")
    raw_tasks = as_list(need(data, "tasks", ""), "tasks")
    task_ids = _unique_ids(raw_tasks, "tasks")
    tix = {tid: m for m, tid in enumerate(task_ids)}
    robots = [_parse_robot(r, i, tix) for i, r in enumerate(raw_robots)]
    _check_unique([r.id for r in robots], "robots")
    table = _robot_table(robots)
    tasks = [_parse_task(t, m, table) for m, t in enumerate(raw_tasks)]
    rix = {r.id: i for i, r in enumerate(robots)}
    edges = _parse_comm(data["comm"], rix) if "comm" in data else None
    initial = _parse_initial(data.get("initial", {}), robots, rix, tix)
    meta = as_dict(data.get("meta", {}), "meta")
    return build_problem(robots, tasks, table, edges, initial, meta)


def _unique_ids(items: list[Any], where: str) -> list[int]:
    ids = [as_int(need(as_dict(t, f"{where}[{i}]"), "id", f"{where}[{i}]"), f"{where}[{i}].id",
                  minimum=0) for i, t in enumerate(items)]
    _check_unique(ids, where)
    return ids


def _check_unique(ids: list[int], where: str) -> None:
    seen: set[int] = set()
    for i, x in enumerate(ids):
        if x in seen:
            raise ProblemError(f"{where}[{i}].id", f"duplicate id {x}")
        seen.add(x)


def _parse_robot(raw: Any, i: int, tix: dict[int, int]) -> Robot:
    w = f"robots[{i}]"
    raw = as_dict(raw, w)
    reject_unknown(raw, {"id", "tasks", "k", "team", "pose", "speed"}, w)
    rid = as_int(need(raw, "id", w), f"{w}.id", minimum=0)
    tasks: list[int] = []
    for j, t in enumerate(as_list(need(raw, "tasks", w), f"{w}.tasks")):
        tid = as_int(t, f"{w}.tasks[{j}]", minimum=0)
        if tid not in tix:
            raise ProblemError(f"{w}.tasks[{j}]", f"unknown task id {tid}")
        if tix[tid] in tasks:
            raise ProblemError(f"{w}.tasks[{j}]", f"task id {tid} listed twice")
        tasks.append(tix[tid])
    k = as_int(raw["k"], f"{w}.k", minimum=1) if "k" in raw and raw["k"] is not None else None
    team = as_str(raw["team"], f"{w}.team") if "team" in raw else None
    if team is not None and team not in ROBOT_TYPES:
        raise ProblemError(f"{w}.team", f"must be one of {', '.join(ROBOT_TYPES)}, got {team!r}")
    pose = as_point(raw["pose"], f"{w}.pose", 3) if "pose" in raw else None
    speed = as_float(raw["speed"], f"{w}.speed", minimum=0.0) if "speed" in raw else None
    return Robot(rid, tuple(tasks), k, team, pose, speed)  # type: ignore[arg-type]


def _robot_table(robots: list[Robot]) -> RobotTable:
    n = len(robots)
    pos = np.full((n, 2), np.nan)
    head = np.full(n, np.nan)
    speed = np.full(n, np.nan)
    for i, r in enumerate(robots):
        if r.pose is not None:
            pos[i] = r.pose[:2]
            head[i] = r.pose[2]
        if r.speed is not None:
            speed[i] = r.speed
    return RobotTable(np.array([r.id for r in robots], dtype=np.int64), pos, head, speed)


def _parse_task(raw: Any, m: int, table: RobotTable) -> Task:
    w = f"tasks[{m}]"
    raw = as_dict(raw, w)
    reject_unknown(raw, {"id", "utility"}, w)
    return Task(int(raw["id"]), parse_utility(need(raw, "utility", w), table, f"{w}.utility"))


def _parse_comm(raw: Any, rix: dict[int, int]) -> list[tuple[int, int]]:
    edges = []
    for e, pair in enumerate(as_list(raw, "comm")):
        items = as_list(pair, f"comm[{e}]")
        if len(items) != 2:
            raise ProblemError(f"comm[{e}]", f"must be a pair of robot ids, got {len(items)} items")
        a, b = (as_int(x, f"comm[{e}][{j}]", minimum=0) for j, x in enumerate(items))
        for j, x in enumerate((a, b)):
            if x not in rix:
                raise ProblemError(f"comm[{e}][{j}]", f"unknown robot id {x}")
        if a == b:
            raise ProblemError(f"comm[{e}]", "a robot cannot be its own neighbour")
        edges.append((rix[a], rix[b]))
    return edges


def _parse_initial(raw: Any, robots: list[Robot], rix: dict[int, int],
                   tix: dict[int, int]) -> np.ndarray:
    init = np.full(len(robots), IDLE, dtype=np.int64)
    for key, val in as_dict(raw, "initial").items():
        i = robot_key(key, rix, f"initial.{key}")
        tid = as_int(val, f"initial.{key}", minimum=IDLE)
        if tid == IDLE:
            continue
        if tid not in tix:
            raise ProblemError(f"initial.{key}", f"unknown task id {tid}")
        if tix[tid] not in robots[i].tasks:
            raise ProblemError(f"initial.{key}", f"task {tid} is not in robot {int(key)}'s tasks")
        init[i] = tix[tid]
    return init


# ---------------------------------------------------------------- saving

def problem_to_json(pr: CoalitionProblem, assign: np.ndarray | None = None) -> dict[str, Any]:
    """The file form of a problem; `assign` (if given) is written as its `initial`."""
    robots = []
    for r in pr.robots:
        d: dict[str, Any] = {"id": r.id, "tasks": [pr.tasks[m].id for m in r.tasks]}
        if r.k is not None:
            d["k"] = r.k
        if r.team is not None:
            d["team"] = r.team
        if r.pose is not None:
            d["pose"] = [round(float(x), 6) for x in r.pose]
        if r.speed is not None:
            d["speed"] = r.speed
        robots.append(d)
    tasks = [{"id": t.id, "utility": t.utility.to_json(pr.table)} for t in pr.tasks]
    out: dict[str, Any] = {"format": FORMAT, "robots": robots, "tasks": tasks}
    if not pr.complete:
        out["comm"] = [[pr.robots[a].id, pr.robots[b].id] for a, b in pr.edges()]
    init = pr.initial if assign is None else assign
    out["initial"] = {str(k): v for k, v in pr.assignment_to_ids(init).items() if v != IDLE}
    if pr.meta:
        out["meta"] = pr.meta
    return out


def save_problem(pr: CoalitionProblem, path: str | Path, assign: np.ndarray | None = None) -> None:
    Path(path).write_text(json.dumps(problem_to_json(pr, assign), indent=1) + "\n")
