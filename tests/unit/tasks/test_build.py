"""problem_from_view: tasks and their ids, bounded capable sets, comm graph, initial."""
from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from swarm.config import load_scenario
from swarm.errors import ConfigError
from swarm.model.problem import IDLE, problem_from_json, problem_to_json
from swarm.model.team import TeamUtility
from swarm.tasks import build
from swarm.tasks.build import (
    problem_from_view,
    team_edges,
)
from swarm.tasks.kinds import task_id, task_ref
from swarm.world.view import DefenderView

CFG = load_scenario("default")


def make_view(pose: np.ndarray, is_scout: np.ndarray, speed: np.ndarray | None = None,
              target_ids: np.ndarray | None = None, target_pos: np.ndarray | None = None,
              cluster_means: np.ndarray | None = None, cluster_std: np.ndarray | None = None,
              resources: np.ndarray | None = None, cell_age: np.ndarray | None = None,
              ids: np.ndarray | None = None, step: int = 7, time: float = 7.0,
              size: float = 100.0, regions: int = 3, cell: float = 5.0) -> DefenderView:
    """A DefenderView of the default workspace with the given defenders and sightings."""
    n = len(pose)
    side = size / regions
    ry, rx = np.divmod(np.arange(regions * regions), regions)
    k = 0 if cluster_means is None else len(cluster_means)
    g = int(np.ceil(size / cell))
    return DefenderView(
        step=step, time=time, size=size,
        ids=np.arange(n, dtype=np.int64) if ids is None else ids,
        is_scout=np.asarray(is_scout, bool), pose=np.asarray(pose, float),
        speed=np.where(is_scout, 6.0, 1.0) if speed is None else speed,
        target_ids=np.empty(0, np.int64) if target_ids is None else target_ids,
        target_pos=np.empty((0, 2)) if target_pos is None else target_pos,
        target_speed=0.9,
        region_centers=np.stack([(rx + 0.5) * side, (ry + 0.5) * side], axis=1),
        region_half=side / 2.0, region_uncertainty=np.linspace(0.2, 1.0, regions * regions),
        cell_age=np.full((g, g), np.inf) if cell_age is None else cell_age, cell=cell,
        resources=np.empty((0, 2)) if resources is None else resources,
        cluster_means=np.empty((0, 2)) if cluster_means is None else cluster_means,
        cluster_std=np.full(k, 0.75) if cluster_std is None else cluster_std,
        cluster_weight=np.full(k, 1.0 / max(k, 1)), cluster_count=np.arange(k))


def busy_view(seed: int = 0) -> DefenderView:
    rng = np.random.default_rng(seed)
    n_scout, n_swat, n_target = 6, 30, 12
    n = n_scout + n_swat
    pose = np.c_[rng.uniform(0, 100, (n, 2)), rng.uniform(-np.pi, np.pi, n)]
    is_scout = np.arange(n) < n_scout
    return make_view(pose, is_scout, ids=np.arange(n, dtype=np.int64) * 2 + 5,
                     target_ids=np.arange(n_target, dtype=np.int64) + 300,
                     target_pos=rng.uniform(0, 100, (n_target, 2)),
                     cluster_means=rng.uniform(15, 85, (3, 2)), cluster_std=np.array([0.5, 1, 3]),
                     resources=rng.uniform(0, 100, (5, 2)))


def test_one_task_per_region_target_and_cluster_with_stable_ids():
    view = busy_view()
    p = problem_from_view(view, CFG)
    ids = [t.id for t in p.tasks]
    assert ids == (list(range(9)) + [1000 + t for t in view.target_ids.tolist()]
                   + [100 + k for k in range(3)])
    assert [t.kind for t in p.tasks] == ["explore"] * 9 + ["capture_time"] * 12 + ["defend"] * 3
    old = replace(CFG, tasks=replace(CFG.tasks, capture_utility="safe_region"))
    assert [t.kind for t in problem_from_view(view, old).tasks][9:21] == ["capture"] * 12
    assert task_ref(task_id("capture", 301)) == ("capture", 301)
    assert task_ref(task_id("defend", 2)) == ("defend", 2) and task_ref(4) == ("explore", 4)
    assert p.meta == {"step": 7, "time": 7.0}


def test_robots_are_the_defenders_in_view_order():
    view = busy_view()
    p = problem_from_view(view, CFG)
    assert [r.id for r in p.robots] == view.ids.tolist()
    assert [r.team for r in p.robots] == ["scout" if s else "swat" for s in view.is_scout]
    assert np.allclose([r.pose for r in p.robots], view.pose)
    assert [r.speed for r in p.robots] == view.speed.tolist()


def test_capable_sets_are_bounded_and_nearest_first():
    view = busy_view()
    t = CFG.tasks
    p = problem_from_view(view, CFG)
    for i, r in enumerate(p.robots):
        xy = view.pose[i, :2]
        kinds = [p.tasks[m].kind for m in r.tasks]
        if view.is_scout[i]:
            d = np.hypot(*(view.region_centers - xy).T)
            assert set(r.tasks) == set(np.argsort(d, kind="stable")[:t.max_explore].tolist())
            continue
        assert "explore" not in kinds
        dt = np.hypot(*(view.target_pos - xy).T)
        want = [j for j in np.argsort(dt, kind="stable")[:t.max_capture] if dt[j] <= t.capture_reach]
        assert sorted(m - 9 for m in r.tasks if task_ref(p.tasks[m].id)[0] == "capture") == sorted(want)
        dc = np.hypot(*(view.cluster_means - xy).T)
        want = [k for k in np.argsort(dc, kind="stable")[:t.max_defend] if dc[k] <= t.defend_reach]
        assert sorted(m - 21 for m in r.tasks if p.tasks[m].kind == "defend") == sorted(want)


def test_comm_edges_scouts_all_to_all_swats_by_range_no_cross_team():
    view = busy_view()
    p = problem_from_view(view, CFG)
    assert not p.complete
    xy, scout = view.pose[:, :2], view.is_scout
    edges = set(p.edges())
    for i in range(p.n_robots):
        for j in range(i + 1, p.n_robots):
            if scout[i] != scout[j]:
                want = False
            elif scout[i]:
                want = True
            else:
                want = bool(np.hypot(*(xy[i] - xy[j])) <= CFG.swat.comm_range)
            assert ((i, j) in edges) == want


@pytest.mark.parametrize("n", [2, 40, 300])
def test_comm_edges_among_all_pairs_equal_the_k_d_trees(n, monkeypatch):
    """A team up to DENSE_TEAM robots has its edges judged among all its pairs, a larger
    one among a k-d tree's candidates: the same edges, pairs at exactly the range included."""
    rng = np.random.default_rng(n)
    pos = rng.uniform(0.0, 60.0, (n, 2))
    pos[:2] = [[10.0, 10.0], [13.0, 14.0]]  # exactly 5 m apart (every figure exact): in range
    members = rng.random(n) < 0.8
    members[:2] = True
    dense = team_edges(members, pos, 5.0)
    monkeypatch.setattr(build, "DENSE_TEAM", 0)
    tree = team_edges(members, pos, 5.0)
    assert dense == tree and (0, 1) in dense
    assert dense == sorted(dense) and all(members[a] and members[b] and a < b
                                          for a, b in dense)


def test_initial_keeps_the_previous_assignment_where_still_valid():
    view = busy_view()
    p = problem_from_view(view, CFG)
    scout, swat = p.robots[0], next(r for r in p.robots if r.team == "swat" and r.tasks)
    gone = next(r for r in p.robots if r.team == "swat" and r.id != swat.id)
    previous = {scout.id: p.tasks[scout.tasks[0]].id, swat.id: p.tasks[swat.tasks[-1]].id,
                gone.id: 1000 + 999, 10_000: 0, p.robots[1].id: IDLE}
    q = problem_from_view(view, CFG, previous)
    got = q.assignment_to_ids(q.initial)
    assert got[scout.id] == previous[scout.id] and got[swat.id] == previous[swat.id]
    assert got[gone.id] == IDLE and got[p.robots[1].id] == IDLE
    assert sum(v != IDLE for v in got.values()) == 2


def test_snapshot_is_a_problem_file_with_the_same_utilities():
    view = busy_view(1)
    p = problem_from_view(view, CFG)
    text = json.dumps(problem_to_json(p))  # plain JSON types only
    q = problem_from_json(json.loads(text))
    r = problem_from_json(problem_to_json(q))
    rng = np.random.default_rng(0)
    tp, tq, tr = TeamUtility(p), TeamUtility(q), TeamUtility(r)
    for m in range(p.n_tasks):
        for _ in range(10):
            c = tuple(sorted(rng.choice(p.n_robots, rng.integers(0, 6), replace=False).tolist()))
            assert tq.f(m, c) == pytest.approx(tp.f(m, c), rel=1e-6, abs=1e-9)
            assert tr.f(m, c) == tq.f(m, c)
    assert problem_to_json(r) == problem_to_json(q)


def test_empty_view_and_too_many_regions():
    view = make_view(np.empty((0, 3)), np.empty(0, bool))
    p = problem_from_view(view, CFG)
    assert p.n_robots == 0 and [t.kind for t in p.tasks] == ["explore"] * 9
    with pytest.raises(ConfigError, match="world.regions"):
        problem_from_view(make_view(np.empty((0, 3)), np.empty(0, bool), regions=11), CFG)
