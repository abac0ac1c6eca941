"""Motion strategies: capture, coverage and encirclement behaviour with unicycle robots."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from swarm.model.problem import IDLE
from swarm.tasks.apollonius import safe_region_far_point
from swarm.tasks.build import problem_from_view
from swarm.tasks.defend import ring_radius
from swarm.tasks.kinds import task_id
from swarm.tasks.motion import motion_goals
from swarm.world.kinematics import goto, unicycle_step

from .test_build import CFG, make_view

DT = 1.0


def assign_all(problem, task_id: int) -> np.ndarray:
    m = next(k for k, t in enumerate(problem.tasks) if t.id == task_id)
    return np.array([m if m in r.tasks else IDLE for r in problem.robots], dtype=np.int64)


def capture_bound(dists: np.ndarray, v_p: float, v_e: float, w_max: float, r_c: float) -> int:
    """Steps within which parallel pursuit from three sides captures (docs/tasks.md):
    t_turn + (mean D_0 + v_e t_turn - r_c) / sqrt(v_p^2 - v_e^2), plus one step."""
    t_turn = math.pi / w_max
    return math.ceil(t_turn + (dists.mean() + v_e * t_turn - r_c)
                     / math.sqrt(v_p ** 2 - v_e ** 2)) + 1


@pytest.mark.parametrize("evader_rule", ["far_point", "away_from_centroid"])
@pytest.mark.parametrize("phase,facing", [(0.0, True), (0.7, False), (2.0, True), (4.0, False)])
def test_three_pursuers_from_three_sides_capture_within_the_bound(evader_rule, phase, facing):
    """3 SWATs (1 m/s, 1.5 rad/s) 120 degrees apart at 15, 20, 25 m; the evader runs at
    0.9 m/s to the farthest point of its safe region (its best escape) or straight away
    from the pursuers' centroid. Bound (docs/tasks.md, capture): under parallel pursuit
    each line of sight keeps its direction, so with three unit lines of sight r_i summing
    to zero the sum of distances falls at >= 3 sqrt(v_p^2 - v_e^2) whatever the evader
    does, and the nearest pursuer is within r_c = 3 m by
    T = t_turn + (mean D_0 + v_e t_turn - r_c) / sqrt(v_p^2 - v_e^2), t_turn = pi / w_max
    (one turn of the unicycle, during which the evader may gain v_e t_turn), plus one
    step for the 1 s discretisation: 47 s here. The centroid rule is checked against the
    same bound."""
    e = np.array([50.0, 50.0])
    dists = np.array([15.0, 20.0, 25.0])
    ang = phase + 2.0 * np.pi * np.arange(3) / 3
    xy = e + dists[:, None] * np.c_[np.cos(ang), np.sin(ang)]
    head = ang + np.pi if facing else ang  # facing the evader, or facing away
    pose = np.c_[xy, head]
    vmax, wmax = np.full(3, CFG.swat.speed), np.full(3, CFG.swat.turn_rate)
    v_e = 0.9
    bound = capture_bound(dists, CFG.swat.speed, v_e, CFG.swat.turn_rate, CFG.ranges.capture)
    view = make_view(pose, np.zeros(3, bool), target_ids=np.array([7]), target_pos=e[None])
    problem = problem_from_view(view, CFG)
    assign = assign_all(problem, task_id("capture", 7))
    assert (assign != IDLE).all()
    for step in range(1, bound + 1):
        view = make_view(pose, np.zeros(3, bool), target_ids=np.array([7]), target_pos=e[None])
        goals = motion_goals(view, problem, assign, CFG)
        if evader_rule == "far_point":
            d = safe_region_far_point(e, v_e, pose[:, :2], vmax, 100.0) - e
        else:
            d = e - pose[:, :2].mean(axis=0)
        n = float(np.hypot(*d))
        pose = unicycle_step(pose, goto(pose, goals, vmax, wmax, DT), DT, 100.0)
        if n > 1e-9:
            e = np.clip(e + min(v_e * DT, n) * d / n, 0.0, 100.0)
        if np.min(np.hypot(*(pose[:, :2] - e).T)) <= CFG.ranges.capture:
            break
    else:
        pytest.fail(f"not captured within {bound} s")
    assert step <= bound


def coverage_bound(n_cells: int, d_max: float, r_s: float, v: float, w_max: float) -> int:
    """Steps within which a lone scout marks every cell (docs/tasks.md, explore): at most
    one trip per cell, each at most one turn plus the flight until the target is within
    sensing range."""
    turn = math.ceil(math.pi / (w_max * DT))
    return n_cells * (turn + math.ceil(max(d_max - r_s, 0.0) / (v * DT)))


@pytest.mark.parametrize("region,start", [(0, (3.0, 3.0, math.pi)), (4, (50.0, 50.0, 0.0)),
                                          (8, (97.0, 66.0, 1.0)), (2, (70.0, 30.0, -2.0))])
def test_lone_scout_covers_its_region_within_the_bound(region, start):
    """A SCOUT (6 m/s, 3 rad/s) assigned to one region; every second the cells whose centre
    lies within 10 m of it are marked seen. Bound (docs/tasks.md): it heads for the
    nearest never-seen cell of the region (all tie as oldest), so each trip marks at least
    its target, and a trip lasts at most ceil(pi / (w_max dt)) turning steps plus
    ceil((d_max - r_s) / (v dt)) flying steps, d_max = the diameter of the hull of the
    start and the region's cell centres: N_cells * trip."""
    r_s, v, w = 10.0, CFG.scout.speed, CFG.scout.turn_rate
    pose = np.array([start], dtype=float)
    g = 20
    centres = (np.arange(g) + 0.5) * 5.0
    cx, cy = np.meshgrid(centres, centres)  # [row=y, col=x]
    last = np.full((g, g), -np.inf)
    side = 100.0 / 3
    mine = (np.floor(cx / side) == region % 3) & (np.floor(cy / side) == region // 3)
    pts = np.c_[cx[mine], cy[mine]].tolist() + [list(start[:2])]
    d_max = max(math.dist(a, b) for a in pts for b in pts)
    bound = coverage_bound(int(mine.sum()), d_max, r_s, v, w)

    def mark(t: float) -> None:
        last[np.hypot(cx - pose[0, 0], cy - pose[0, 1]) <= r_s] = t

    mark(0.0)
    view = make_view(pose, np.array([True]), cell_age=0.0 - last)
    problem = problem_from_view(view, replace(CFG, tasks=replace(CFG.tasks, max_explore=9)))
    assign = np.array([next(m for m, t in enumerate(problem.tasks) if t.id == region)])
    for t in range(1, bound + 1):
        view = make_view(pose, np.array([True]), cell_age=(t - 1.0) - last, time=t - 1.0)
        goals = motion_goals(view, problem, assign, CFG)
        pose = unicycle_step(pose, goto(pose, goals, np.array([v]), np.array([w]), DT), DT, 100.0)
        mark(float(t))
        if np.isfinite(last[mine]).all():
            break
    assert np.isfinite(last[mine]).all(), f"cells left unseen after {bound} s"


@pytest.mark.parametrize("m,seed", [(3, 0), (5, 1), (7, 2), (8, 3)])
def test_defenders_reach_an_even_ring(m, seed):
    """SWATs (1 m/s, 1.5 rad/s) start anywhere within 20 m of the cluster; every slot is
    at most 20 sqrt(2) + R m away, about 37 s of driving plus one turn; after 60 steps
    their bearings around the centre are evenly spaced and their radii are R."""
    rng = np.random.default_rng(seed)
    c = np.array([40.0, 60.0])
    pose = np.c_[c + rng.uniform(-20, 20, (m, 2)), rng.uniform(-np.pi, np.pi, m)]
    means, std = c[None], np.array([0.75])
    view = make_view(pose, np.zeros(m, bool), cluster_means=means, cluster_std=std)
    problem = problem_from_view(view, CFG)
    assign = assign_all(problem, task_id("defend", 0))
    vmax, wmax = np.full(m, CFG.swat.speed), np.full(m, CFG.swat.turn_rate)
    for _ in range(60):
        view = make_view(pose, np.zeros(m, bool), cluster_means=means, cluster_std=std)
        goals = motion_goals(view, problem, assign, CFG)
        pose = unicycle_step(pose, goto(pose, goals, vmax, wmax, DT), DT, 100.0)
    R = ring_radius(0.75, CFG.ranges.capture)
    d = pose[:, :2] - c
    assert np.abs(np.hypot(*d.T) - R).max() < 0.25
    a = np.sort(np.arctan2(d[:, 1], d[:, 0]))
    gaps = np.diff(np.r_[a, a[0] + 2 * np.pi])
    assert np.abs(gaps - 2 * np.pi / m).max() < 0.05


def test_idle_and_unknown_defenders_hold_and_scouts_take_distinct_cells():
    pose = np.array([[10.0, 10.0, 0.0], [12.0, 10.0, 0.0], [50.0, 50.0, 0.0], [60, 60, 0]])
    scout = np.array([True, True, False, False])
    view = make_view(pose, scout, target_ids=np.array([3]), target_pos=np.array([[55.0, 52.0]]))
    problem = problem_from_view(view, CFG)
    assign = np.array([0, 0, IDLE, IDLE])
    goals = motion_goals(view, problem, assign, CFG)
    assert np.isfinite(goals[:2]).all() and not np.allclose(goals[0], goals[1])
    assert np.isnan(goals[2:]).all()
    # a defender the (older) problem does not know holds too
    later = make_view(np.vstack([pose, [[5.0, 5.0, 0.0]]]), np.r_[scout, True])
    assert np.isnan(motion_goals(later, problem, assign, CFG)[4]).all()


def test_pursuer_chases_the_last_known_position_of_a_lost_target():
    pose = np.array([[40.0, 50.0, 0.0]])
    seen = make_view(pose, np.array([False]), target_ids=np.array([3]),
                     target_pos=np.array([[50.0, 50.0]]))
    problem = problem_from_view(seen, CFG)
    assign = assign_all(problem, task_id("capture", 3))
    lost = make_view(pose, np.array([False]))
    g_seen, g_lost = (motion_goals(v, problem, assign, CFG) for v in (seen, lost))
    assert np.allclose(g_seen, g_lost) and np.isfinite(g_lost).all()
