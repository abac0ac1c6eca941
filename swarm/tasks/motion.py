"""Motion strategies of the three tasks: a goal point per defender (docs/tasks.md).

- explore: the scouts of a region go to distinct cells among its oldest (Hungarian
  assignment by distance);
- capture: parallel pursuit (Petrosjan's Pi-strategy) on the Apollonius circles: each
  pursuer heads for the point of its own Apollonius circle on the evader's best escape
  line, the ray to the farthest point of the evader's safe region;
- defend: slots evenly spaced on the ring around the estimated cluster (Hungarian
  assignment);
- idle (or a task that is gone): NaN, hold position.

The agent turns goals into (v, omega) with `swarm.world.kinematics.goto`. Metres, seconds.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.optimize import linear_sum_assignment

from swarm.config import ScenarioCfg
from swarm.model.problem import IDLE, CoalitionProblem
from swarm.tasks.build import task_ref
from swarm.tasks.capture import Capture, disc_exit, safe_region_far_point
from swarm.tasks.defend import Defend, ring_radius
from swarm.world.view import DefenderView


def cell_centres(view: DefenderView) -> np.ndarray:
    """(G, G, 2) centres of the in-workspace part of each coverage cell [row=y, col=x]."""
    g = view.cell_age.shape[0]
    lo = np.arange(g) * view.cell
    mid = (lo + np.minimum(lo + view.cell, view.size)) / 2.0
    cy, cx = np.meshgrid(mid, mid, indexing="ij")
    return np.stack([cx, cy], axis=2)


def region_cells(view: DefenderView, region: int) -> tuple[np.ndarray, np.ndarray]:
    """(centres (C, 2), ages (C,)) of the cells of a region: those whose centre is nearest
    (L-inf) to the region's centre."""
    xy = cell_centres(view).reshape(-1, 2)
    linf = np.max(np.abs(xy[:, None, :] - view.region_centers[None]), axis=2)
    mine = np.argmin(linf, axis=1) == region
    return xy[mine], view.cell_age.reshape(-1)[mine]


def explore_goals(pos: np.ndarray, cells: np.ndarray, ages: np.ndarray, band: float,
                  fallback: np.ndarray) -> np.ndarray:
    """(m, 2) distinct target cells for m scouts: the cells within `band` seconds of the
    oldest age (all never-seen cells, age inf, tie), topped up to m with the next oldest,
    matched to the scouts by the Hungarian method on distance. Scouts left without a cell
    (more scouts than cells) go to `fallback`."""
    goals = np.tile(np.asarray(fallback, float), (len(pos), 1))
    if len(cells) == 0 or len(pos) == 0:
        return goals
    order = np.argsort(-ages, kind="stable")
    cand = np.flatnonzero(ages >= ages[order[0]] - band)
    if len(cand) < len(pos):
        cand = order[:len(pos)]
    cost = np.hypot(*(pos[:, None, :] - cells[cand][None]).transpose(2, 0, 1))
    rows, cols = linear_sum_assignment(cost)
    goals[rows] = cells[cand[cols]]
    return goals


def capture_goals(evader: np.ndarray, evader_speed: float, pos: np.ndarray, speed: np.ndarray,
                  size: float) -> np.ndarray:
    """(m, 2) parallel-pursuit goals: the point where each pursuer's Apollonius circle
    meets the ray from the evader to the farthest point of its safe region. Both reach that
    point at the same time, so the line of sight keeps its direction and every Apollonius
    disc is contained in the previous one (Petrosjan 1993). A pursuer that is not faster,
    or an evader with nowhere to go, gets pure pursuit (the evader's position)."""
    e = np.clip(np.asarray(evader, dtype=float), 0.0, size)
    goals = np.tile(e, (len(pos), 1))
    far = safe_region_far_point(e, evader_speed, pos, speed, size)
    dist = float(np.hypot(*(far - e)))
    if dist <= 1e-9 or len(pos) == 0:
        return goals
    u = (far - e) / dist
    t = disc_exit(e, evader_speed, pos, speed, u[None])[:, 0]
    ok = np.isfinite(t)
    goals[ok] = e + t[ok, None] * u
    return goals


def ring_slots(center: np.ndarray, radius: float, pos: np.ndarray) -> np.ndarray:
    """(m, 2) goals evenly spaced on the ring: the first defender (lowest id) keeps its
    bearing and goes radially, fixing the ring's phase; the others take the remaining
    slots by the Hungarian method on distance."""
    m = len(pos)
    if m == 0:
        return np.empty((0, 2))
    d0 = pos[0] - center
    phase = math.atan2(d0[1], d0[0]) if np.hypot(*d0) > 1e-9 else 0.0
    a = phase + 2.0 * np.pi * np.arange(m) / m
    slots = center + radius * np.stack([np.cos(a), np.sin(a)], axis=1)
    goals = np.empty((m, 2))
    goals[0] = slots[0]
    if m > 1:
        cost = np.hypot(*(pos[1:, None, :] - slots[None, 1:]).transpose(2, 0, 1))
        rows, cols = linear_sum_assignment(cost)
        goals[1 + rows] = slots[1 + cols]
    return goals


def _groups(view: DefenderView, problem: CoalitionProblem,
            assignment: np.ndarray) -> dict[int, list[int]]:
    """Task id -> view indices of its members (view order), for defenders in the problem."""
    where = {int(r.id): i for i, r in enumerate(problem.robots)}
    out: dict[int, list[int]] = {}
    for d, rid in enumerate(view.ids.tolist()):
        i = where.get(int(rid))
        if i is not None and int(assignment[i]) != IDLE:
            out.setdefault(problem.tasks[int(assignment[i])].id, []).append(d)
    return out


def _task_goals(view: DefenderView, problem: CoalitionProblem, task_id: int,
                members: np.ndarray, cfg: ScenarioCfg) -> np.ndarray | None:
    kind, ref = task_ref(task_id)
    pos, speed = view.pose[members, :2], view.speed[members]
    util = next((t.utility for t in problem.tasks if t.id == task_id), None)
    if kind == "explore" and 0 <= ref < len(view.region_centers):
        cells, ages = region_cells(view, ref)
        return explore_goals(pos, cells, ages, cfg.world.dt, view.region_centers[ref])
    if kind == "capture":
        hit = np.flatnonzero(view.target_ids == ref)
        if len(hit):
            e = view.target_pos[hit[0]]
        elif isinstance(util, Capture):  # out of sight now: its last known position
            e = np.asarray(util.evader)
        else:
            return None
        return capture_goals(e, view.target_speed, pos, speed, view.size)
    if kind == "defend":
        if 0 <= ref < len(view.cluster_means):
            c = view.cluster_means[ref]
            return ring_slots(c, ring_radius(view.cluster_std[ref], cfg.ranges.capture), pos)
        if isinstance(util, Defend):
            return ring_slots(np.asarray(util.center), util.radius, pos)
    return None


def motion_goals(view: DefenderView, problem: CoalitionProblem, assignment: np.ndarray,
                 cfg: ScenarioCfg) -> np.ndarray:
    """(D, 2) goal point of each defender (view order), NaN = hold: idle, not in the
    problem, or its task is gone. `assignment` is over the problem's robot indices."""
    goals = np.full((view.n_defenders, 2), np.nan)
    for task_id, members in _groups(view, problem, np.asarray(assignment)).items():
        idx = np.asarray(members, dtype=np.int64)
        g = _task_goals(view, problem, task_id, idx, cfg)
        if g is not None:
            goals[idx] = g
    return goals


def motion_goal(view: DefenderView, problem: CoalitionProblem, assignment: np.ndarray,
                cfg: ScenarioCfg, robot: int) -> np.ndarray:
    """The (2,) goal of one defender (world id `robot`), NaN = hold: what one agent computes.

    Only the robot's own coalition is evaluated, with the same members in the same order
    as `motion_goals`, so the goal equals that row of `motion_goals` bit for bit."""
    hit = np.flatnonzero(view.ids == robot)
    if len(hit) == 0:
        return np.full(2, np.nan)
    d = int(hit[0])
    for task_id, members in _groups(view, problem, np.asarray(assignment)).items():
        if d in members:
            idx = np.asarray(members, dtype=np.int64)
            g = _task_goals(view, problem, task_id, idx, cfg)
            return np.full(2, np.nan) if g is None else g[members.index(d)]
    return np.full(2, np.nan)
