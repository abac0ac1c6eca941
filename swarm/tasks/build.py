"""The coalition problem F = (R, Omega, f, K) (paper eq. 1) of one simulation step.

`problem_from_view` turns what the defenders know (a DefenderView) into a problem: one
`explore` task per region, one `capture` task per detected target, one `defend` task per
estimated cluster; bounded capable sets; the teams' communication graphs. Task ids are
stable across steps (docs/tasks.md):

    explore region r -> r,   defend cluster k -> 100 + k,   capture target t -> 1000 + t.

Metres, seconds.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from scipy.spatial import cKDTree

from swarm.config import ScenarioCfg
from swarm.errors import ConfigError
from swarm.model.problem import IDLE, CoalitionProblem, Robot, Task, build_problem
from swarm.model.utility import RobotTable, Utility
from swarm.tasks.capture import make_capture
from swarm.tasks.defend import make_defend, ring_radius
from swarm.tasks.explore import make_explore, sweep_rate
from swarm.world.view import DefenderView

DEFEND_BASE = 100  # task id of cluster k is DEFEND_BASE + k
CAPTURE_BASE = 1000  # task id of target t is CAPTURE_BASE + t
EXPLORE_WEIGHT = 1.0  # value of a region whose cells are all uncertain
ARRIVAL_WEIGHT = 1.0  # value of one resource expected to arrive in a cluster
CAPTURE_RAYS = 32  # sampled escape directions of a capture utility


def explore_task_id(region: int) -> int:
    return int(region)


def defend_task_id(cluster: int) -> int:
    return DEFEND_BASE + int(cluster)


def capture_task_id(target: int) -> int:
    return CAPTURE_BASE + int(target)


def task_ref(task_id: int) -> tuple[str, int]:
    """(kind, region / cluster / target id) named by a task id of this scheme."""
    if task_id >= CAPTURE_BASE:
        return "capture", task_id - CAPTURE_BASE
    if task_id >= DEFEND_BASE:
        return "defend", task_id - DEFEND_BASE
    return "explore", task_id


def capture_value(target: np.ndarray, resources: np.ndarray, target_speed: float,
                  horizon: float) -> float:
    """1 + exp(-d / (v_t * horizon)): one capture, plus the threat of a target d metres
    from the nearest known available resource (about the chance it takes it in time)."""
    if len(resources) == 0 or target_speed <= 0.0:
        return 1.0
    d = float(np.min(np.hypot(*(resources - target).T)))
    return 1.0 + math.exp(-d / (target_speed * horizon))


def cluster_value(count: float, weight: float, horizon: float, period: float) -> float:
    """Known available resources in the cluster plus ARRIVAL_WEIGHT times the resources
    expected to arrive in it over the horizon (one every `period` s, share `weight`)."""
    return float(count) + ARRIVAL_WEIGHT * float(weight) * horizon / period


def _tasks(view: DefenderView, cfg: ScenarioCfg, table: RobotTable) -> list[Task]:
    t = cfg.tasks
    window = cfg.coordination.period * cfg.world.dt
    rate = sweep_rate(cfg.scout.sensing, cfg.scout.speed, window, view.region_half)
    tasks = [Task(explore_task_id(r), make_explore(
        EXPLORE_WEIGHT, float(np.clip(view.region_uncertainty[r], 0.0, 1.0)), tuple(c),
        view.region_half, rate, t.horizon, table))
        for r, c in enumerate(view.region_centers)]
    for tid, tp in zip(view.target_ids.tolist(), view.target_pos):
        e = np.clip(tp, 0.0, view.size)
        v = capture_value(e, view.resources, view.target_speed, t.horizon)
        tasks.append(Task(capture_task_id(tid), make_capture(
            v, tuple(e), view.target_speed, view.size, table, CAPTURE_RAYS)))
    cap = cfg.ranges.capture
    for k, mean in enumerate(view.cluster_means):
        v = cluster_value(view.cluster_count[k], view.cluster_weight[k], t.horizon,
                          cfg.resources.period)
        tasks.append(Task(defend_task_id(k), make_defend(
            v, tuple(mean), ring_radius(view.cluster_std[k], cap), 2.0 * cap, t.horizon,
            table)))
    return tasks


def nearest_ranked(src: np.ndarray, dst: np.ndarray, reach: float, most: int) -> list[list[int]]:
    """For each source point, the indices of at most `most` destination points within
    `reach` metres (inclusive), nearest first (ties by index)."""
    if len(dst) == 0 or most <= 0:
        return [[] for _ in range(len(src))]
    d = np.hypot(*(src[:, None, :] - dst[None, :, :]).transpose(2, 0, 1))
    order = np.argsort(d, axis=1, kind="stable")[:, :most]
    return [[int(j) for j in row if d[i, j] <= reach] for i, row in enumerate(order)]


def _capable(view: DefenderView, cfg: ScenarioCfg, n_regions: int,
             n_targets: int) -> list[tuple[int, ...]]:
    """Capable sets as task indices (explore, then capture, then defend tasks)."""
    t, xy = cfg.tasks, view.pose[:, :2]
    explore = nearest_ranked(xy, view.region_centers, math.inf, t.max_explore)
    capture = nearest_ranked(xy, view.target_pos, t.capture_reach, t.max_capture)
    defend = nearest_ranked(xy, view.cluster_means, t.defend_reach, t.max_defend)
    out = []
    for i, scout in enumerate(view.is_scout.tolist()):
        if scout:
            out.append(tuple(sorted(explore[i])))
        else:
            out.append(tuple(sorted([n_regions + j for j in capture[i]]
                                    + [n_regions + n_targets + k for k in defend[i]])))
    return out


def team_edges(members: np.ndarray, pos: np.ndarray, comm_range: float) -> list[tuple[int, int]]:
    """Edges (robot index pairs) among one team: within `comm_range` metres (inclusive),
    or all pairs when the range is 0 (team-wide radio)."""
    idx = np.flatnonzero(members)
    if comm_range <= 0.0:
        return [(int(a), int(b)) for a, b in itertools.combinations(idx.tolist(), 2)]
    pairs = cKDTree(pos[idx]).query_pairs(r=comm_range, output_type="ndarray")
    return sorted((int(idx[a]), int(idx[b])) for a, b in pairs)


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


def _skeleton_tasks(view: DefenderView) -> list[Task]:
    """The tasks of `_tasks` (same ids, same order) with no utilities."""
    none = Unvalued()
    return ([Task(explore_task_id(r), none) for r in range(len(view.region_centers))]
            + [Task(capture_task_id(t), none) for t in view.target_ids.tolist()]
            + [Task(defend_task_id(k), none) for k in range(len(view.cluster_means))])


def problem_from_view(view: DefenderView, cfg: ScenarioCfg,
                      previous: dict[int, int] | None = None,
                      skeleton: bool = False) -> CoalitionProblem:
    """The coalition problem of this step over the defenders in view order (robot id =
    world id); `previous` (world robot id -> task id) seeds `initial` where still valid.

    `skeleton`: the same robots, tasks, capable sets and `initial`, without the task
    utilities and without the radio graph -- what a robot needs between coordination
    triggers (its carried task and its coalition, for motion), at a third of the cost."""
    n_regions, n_clusters = len(view.region_centers), len(view.cluster_means)
    if n_regions > DEFEND_BASE:
        raise ConfigError(f"world.regions: at most {math.isqrt(DEFEND_BASE)} per side "
                          f"(task ids of regions must stay below {DEFEND_BASE})")
    if n_clusters > CAPTURE_BASE - DEFEND_BASE:
        raise ConfigError(f"resources.clusters: at most {CAPTURE_BASE - DEFEND_BASE}")
    table = RobotTable(np.asarray(view.ids, dtype=np.int64), view.pose[:, :2].astype(float),
                       view.pose[:, 2].astype(float), view.speed.astype(float))
    tasks = _skeleton_tasks(view) if skeleton else _tasks(view, cfg, table)
    capable = _capable(view, cfg, n_regions, len(view.target_ids))
    robots = [Robot(int(rid), capable[i], None, "scout" if scout else "swat",
                    (float(x), float(y), float(h)), float(v))
              for i, (rid, scout, (x, y, h), v) in enumerate(zip(
                  view.ids.tolist(), view.is_scout.tolist(), view.pose.tolist(),
                  view.speed.tolist()))]
    xy = table.pos
    edges = [] if skeleton else (team_edges(view.is_scout, xy, cfg.scout.comm_range)
                                 + team_edges(~view.is_scout, xy, cfg.swat.comm_range))
    meta = {"step": int(view.step), "time": float(view.time)}
    return build_problem(robots, tasks, table, edges, _initial(robots, tasks, previous), meta)


def utility_of(problem: CoalitionProblem, task_id: int) -> Utility | None:
    """The utility of the task with this id, None when the problem has no such task."""
    for t in problem.tasks:
        if t.id == task_id:
            return t.utility
    return None
