"""The team's view on the wire is exact, and one agent's motion goal is its row of the
team's: what makes a process-per-robot run equal to the in-process one."""
from __future__ import annotations

import numpy as np
import pytest

from swarm.config import load_scenario
from swarm.model.team import TeamUtility
from swarm.protocol.codec import decode, encode
from swarm.protocol.views import from_wire, tasks_of, to_wire
from swarm.tasks.build import problem_from_view
from swarm.tasks.motion import motion_goal, motion_goals
from swarm.world.knowledge import Knowledge
from swarm.world.sim import World
from swarm.world.view import keep_defenders

FIELDS = ("ids", "is_scout", "pose", "speed", "target_ids", "target_pos", "region_centers",
          "region_uncertainty", "cell_age", "resources", "cluster_means", "cluster_std",
          "cluster_weight", "cluster_count")


def views(steps: int = 40, seed: int = 2):
    cfg = load_scenario("default").scaled(40)
    world, know = World(cfg, seed), Knowledge(cfg)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        know.update(world.observe())
        yield cfg, know.view()
        d = world.n_defenders
        world.step(np.column_stack([rng.uniform(0, 1, d), rng.uniform(-1, 1, d)]))


def test_a_view_survives_the_wire_bit_for_bit():
    for _, view in views():
        tasks = np.arange(len(view.ids)) % 3 - 1
        msg = decode(encode(to_wire(view, tasks, 4)))
        back = from_wire(msg)
        for name in FIELDS:
            a, b = getattr(view, name), getattr(back, name)
            assert a.shape == b.shape and a.dtype.kind == b.dtype.kind, name
            assert np.array_equal(a, b), name
        assert (back.step, back.time, back.size, back.cell) == (view.step, view.time,
                                                                view.size, view.cell)
        assert tasks_of(msg) == dict(zip(view.ids.tolist(), tasks.tolist()))
        assert msg.trigger == 4


def test_the_problem_built_from_a_received_view_is_the_same():
    for cfg, view in list(views())[::10]:
        prev = {int(i): -1 for i in view.ids}
        a = problem_from_view(view, cfg, prev)
        b = problem_from_view(from_wire(decode(encode(to_wire(view, np.full(len(view.ids), -1),
                                                              -1)))), cfg, prev)
        assert np.array_equal(a.capable, b.capable) and a.neighbours == b.neighbours
        assert [t.id for t in a.tasks] == [t.id for t in b.tasks]
        ta, tb = TeamUtility(a), TeamUtility(b)
        rng = np.random.default_rng(0)
        for _ in range(5):
            assign = np.array([rng.choice([-1, *r.tasks]) for r in a.robots], dtype=np.int64)
            assert ta.rho(assign) == tb.rho(assign)


def test_one_robots_goal_is_its_row_of_the_teams_goals():
    cfg = load_scenario("default").scaled(40)
    world, know = World(cfg, 0), Knowledge(cfg)
    know.update(world.observe())
    view = know.view()
    problem = problem_from_view(view, cfg)
    rng = np.random.default_rng(1)
    for _ in range(5):
        assign = np.array([rng.choice([-1, *r.tasks]) for r in problem.robots], dtype=np.int64)
        team = motion_goals(view, problem, assign, cfg)
        for d, rid in enumerate(view.ids.tolist()):
            one = motion_goal(view, problem, assign, cfg, rid)
            assert np.array_equal(one, team[d], equal_nan=True)
    assert np.isnan(motion_goal(view, problem, assign, cfg, 10_000)).all()


def test_keep_defenders_drops_the_lost_robots_only():
    _, view = next(iter(views(1)))
    keep = np.ones(len(view.ids), dtype=bool)
    keep[[0, 3]] = False
    sub = keep_defenders(view, keep)
    assert sub.ids.tolist() == [i for i in view.ids.tolist() if i not in (0, 3)]
    assert np.array_equal(sub.pose, view.pose[keep])
    assert np.array_equal(sub.cell_age, view.cell_age)


@pytest.mark.parametrize("bad", [{"grid": 3}, {"tasks": (1,)}])
def test_an_inconsistent_view_is_refused_by_the_codec(bad):
    import dataclasses

    import msgpack

    _, view = next(iter(views(1)))
    msg = to_wire(view, np.full(len(view.ids), -1), -1)
    fields = [getattr(msg, f.name) for f in dataclasses.fields(msg)]
    names = [f.name for f in dataclasses.fields(msg)]
    for k, v in bad.items():
        fields[names.index(k)] = v
    from swarm.protocol.codec import SCHEMA, DropCounter

    drops = DropCounter()
    data = msgpack.packb([SCHEMA, "view", fields], use_bin_type=True)
    assert decode(data, drops) is None and drops["values"] == 1


def test_a_skeleton_problem_carries_tasks_and_moves_robots_as_the_full_one():
    for cfg, view in list(views())[::8]:
        prev = {int(i): (1000 + int(view.target_ids[0]) if len(view.target_ids) and i % 2
                         else int(i) % 9) for i in view.ids}
        full = problem_from_view(view, cfg, prev)
        bare = problem_from_view(view, cfg, prev, skeleton=True)
        assert [t.id for t in bare.tasks] == [t.id for t in full.tasks]
        assert np.array_equal(bare.capable, full.capable)
        assert np.array_equal(bare.initial, full.initial)
        goals = motion_goals(view, full, full.initial, cfg)
        for d, rid in enumerate(view.ids.tolist()):
            assert np.array_equal(motion_goal(view, bare, bare.initial, cfg, rid), goals[d],
                                  equal_nan=True)
        with pytest.raises(RuntimeError, match="skeleton"):
            bare.tasks[0].utility.value(np.array([0]))
