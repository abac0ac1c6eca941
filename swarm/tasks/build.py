"""The coalition problem F = (R, Omega, f, K) (paper eq. 1) of one simulation step.

`problem_from_view` turns what the defenders know (a DefenderView) into a problem: the
tasks of every kind of `swarm.tasks.kinds.KINDS` (one `explore` task per region, one
`capture` task per detected target, one `defend` task per estimated cluster, in that
order); bounded capable sets; the teams' communication graphs. Task ids are stable across
steps (docs/tasks.md): each kind's id base plus the task's region / target / cluster.

Metres, seconds.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from swarm.config import ScenarioCfg
from swarm.errors import ConfigError
from swarm.model.problem import IDLE, CoalitionProblem, Robot, Task, build_problem
from swarm.model.utility import RobotTable
from swarm.tasks.kinds import KINDS
from swarm.world.targets import pairs_within
from swarm.world.view import DefenderView


def _tasks(view: DefenderView, cfg: ScenarioCfg, table: RobotTable,
           refs: list[list[int]]) -> list[Task]:
    return [Task(kind.task_id(ref), u) for kind, rs in zip(KINDS, refs)
            for ref, u in zip(rs, kind.utilities(view, cfg, table))]


def _capable(view: DefenderView, cfg: ScenarioCfg,
             refs: list[list[int]]) -> list[tuple[int, ...]]:
    """Capable sets as task indices, each kind's tasks after the previous kind's."""
    offsets = np.cumsum([0] + [len(r) for r in refs])[:-1].tolist()
    per_kind = [kind.capable(view, cfg) for kind in KINDS]
    by_team = {team: [(off, cap) for kind, off, cap in zip(KINDS, offsets, per_kind)
                      if kind.team == team] for team in ("scout", "swat")}
    out = []
    for i, scout in enumerate(view.is_scout.tolist()):
        sets = by_team["scout" if scout else "swat"]
        if len(sets) == 1:  # one kind: shift its positions, no merge
            off, cap = sets[0]
            out.append(tuple(sorted([off + j for j in cap[i]])))
        else:
            out.append(tuple(sorted([off + j for off, cap in sets for j in cap[i]])))
    return out


# up to this many robots in a team, its radio edges are found among all its pairs (a k-d
# tree beyond, whose scipy costs an agent half a second of start-up): the same edges either
# way, judged by the same distance (`swarm.world.targets.pairs_within`)
DENSE_TEAM = 600


def team_edges(members: np.ndarray, pos: np.ndarray, comm_range: float) -> list[tuple[int, int]]:
    """Edges (robot index pairs) among one team: within `comm_range` metres (inclusive),
    or all pairs when the range is 0 (team-wide radio)."""
    idx = np.flatnonzero(members)
    if comm_range <= 0.0:
        return [(int(a), int(b)) for a, b in itertools.combinations(idx.tolist(), 2)]
    at = pos[idx]
    i, j, _ = pairs_within(at, at, np.full(len(idx), comm_range), DENSE_TEAM * DENSE_TEAM)
    keep = i < j  # each pair once, (a, b) with a < b: idx is increasing
    return list(zip(idx[i[keep]].tolist(), idx[j[keep]].tolist(), strict=True))


def _initial(robots: list[Robot], tasks: list[Task], previous: dict[int, int] | None) -> np.ndarray:
    init = np.full(len(robots), IDLE, dtype=np.int64)
    tix = {t.id: m for m, t in enumerate(tasks)}
    for i, r in enumerate(robots):
        m = tix.get((previous or {}).get(r.id, IDLE), IDLE)
        if m != IDLE and m in r.tasks:
            init[i] = m
    return init


@dataclass(frozen=True)
class Unvalued:
    """The utility of a task in a skeleton problem: there is none to evaluate."""

    kind: ClassVar[str] = "unvalued"

    def value(self, members: np.ndarray) -> float:
        raise RuntimeError("a skeleton problem has no utilities (build it with skeleton=False)")

    def to_json(self, robots: RobotTable) -> dict[str, Any]:
        raise RuntimeError("a skeleton problem cannot be saved")


def _skeleton_tasks(refs: list[list[int]]) -> list[Task]:
    """The tasks of `_tasks` (same ids, same order) with no utilities."""
    none = Unvalued()
    return [Task(kind.task_id(ref), none) for kind, rs in zip(KINDS, refs) for ref in rs]


def _refs(view: DefenderView) -> list[list[int]]:
    """Each kind's task refs of this step; refused when a kind's id range overflows."""
    refs = [kind.refs(view) for kind in KINDS]
    for kind, rs in zip(KINDS, refs):
        if rs and max(rs) >= kind.span:
            raise ConfigError(kind.limit or f"{kind.name}: at most {kind.span} tasks")
    return refs


def problem_from_view(view: DefenderView, cfg: ScenarioCfg,
                      previous: dict[int, int] | None = None,
                      skeleton: bool = False) -> CoalitionProblem:
    """The coalition problem of this step over the defenders in view order (robot id =
    world id); `previous` (world robot id -> task id) seeds `initial` where still valid.

    `skeleton`: the same robots, tasks, capable sets and `initial`, without the task
    utilities and without the radio graph -- what a robot needs between coordination
    triggers (its carried task and its coalition, for motion), at a third of the cost."""
    refs = _refs(view)
    table = RobotTable(np.asarray(view.ids, dtype=np.int64), view.pose[:, :2].astype(float),
                       view.pose[:, 2].astype(float), view.speed.astype(float))
    tasks = _skeleton_tasks(refs) if skeleton else _tasks(view, cfg, table, refs)
    capable = _capable(view, cfg, refs)
    robots = [Robot(int(rid), capable[i], None, "scout" if scout else "swat",
                    (float(x), float(y), float(h)), float(v))
              for i, (rid, scout, (x, y, h), v) in enumerate(zip(
                  view.ids.tolist(), view.is_scout.tolist(), view.pose.tolist(),
                  view.speed.tolist()))]
    xy = table.pos
    edges = [] if skeleton else (team_edges(view.is_scout, xy, cfg.scout.comm_range)
                                 + team_edges(~view.is_scout, xy, cfg.swat.comm_range))
    meta = {"step": int(view.step), "time": float(view.time)}
    problem = build_problem(robots, tasks, table, edges, _initial(robots, tasks, previous), meta)
    if not skeleton:
        _expect(problem)
    return problem


def _expect(problem: CoalitionProblem) -> None:
    """Tell each utility that takes the hint (`expect`) which robots can join its task:
    the robots it will ever be asked about, whose per-robot terms it may then compute
    together (a speed-up only; the values are the same)."""
    hints = [(m, expect) for m, task in enumerate(problem.tasks)
             if (expect := getattr(task.utility, "expect", None)) is not None]
    if not hints:
        return
    tasks, robots = np.nonzero(problem.capable[:, :-1].T)  # by task, robots in order
    cuts = np.searchsorted(tasks, np.arange(problem.n_tasks + 1))
    for m, expect in hints:
        expect(robots[cuts[m]:cuts[m + 1]])
