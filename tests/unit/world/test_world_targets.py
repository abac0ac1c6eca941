"""TARGET behaviour and the range queries under it."""
from __future__ import annotations

import itertools

import numpy as np
import pytest

from swarm.config import load_scenario
from swarm.world import targets as tg
from swarm.world.sim import World


def lone_target(seed: int = 0) -> World:
    """One SWAT and one SCOUT parked in a corner, one TARGET at (50, 50) heading east."""
    w = World(load_scenario("default").with_counts(1, 1, 1), seed)
    w.pose[:2] = [[1.0, 1.0, 0.0], [1.0, 1.0, 0.0]]
    w.pose[2] = [50.0, 50.0, 0.0]
    w.waypoints[:] = [90.0, 50.0]
    return w


def test_target_flees_a_swat_that_chases_it() -> None:
    w = lone_target()
    w.pose[0] = [56.0, 50.0, np.pi]  # 6 m ahead, in the way of its waypoint, facing it
    for _ in range(8):
        w.step(np.array([[1.0, 0.0], [0.0, 0.0]]))  # the SWAT drives at it at 1 m/s
    assert w.pose[2, 0] < 50.0  # it turned back west
    assert w.captures == 0  # 0.9 m/s against 1 m/s: 8 s do not close 3 m


def test_target_passes_a_standing_swat_it_does_not_come_close_to() -> None:
    w = lone_target()
    w.pose[0] = [60.0, 55.0, np.pi]  # standing 5 m beside the target's way east
    for _ in range(9):  # before the resources that appear draw it off its way
        w.step(np.zeros((2, 2)))
    assert w.captures == 0 and w.pose[2, 0] > 58.0 and abs(w.pose[2, 1] - 50.0) < 1e-6
    np.testing.assert_array_equal(w.waypoints, [[90.0, 50.0]])  # it did not flee


def test_target_turns_from_a_standing_swat_in_its_way() -> None:
    w = lone_target()
    w.pose[0] = [56.0, 50.0, np.pi]  # standing right in its way
    closest = np.inf
    for _ in range(20):
        w.step(np.zeros((2, 2)))
        closest = min(closest, float(np.hypot(*(w.pose[2, :2] - w.pose[0, :2]))))
    assert w.captures == 0 and closest > 3.0


def test_target_heads_for_a_seen_resource_and_takes_it() -> None:
    w = lone_target()
    w.pose[2, 2] = np.pi / 2  # heading north, the resource is 6 m to the west
    w.pool.add(np.array([[44.0, 50.0]]))
    gaps = [6.0]
    for _ in range(12):
        if w.step(np.zeros((2, 2))).taken:
            break
        gaps.append(float(np.hypot(*(w.pose[2, :2] - [44.0, 50.0]))))
    assert w.taken == 1 and len(w.pool) == 0
    assert all(b <= a + 1e-9 for a, b in itertools.pairwise(gaps))


def swats(xy: list[list[float]], heading: list[float] | None = None,
          speed: list[float] | None = None) -> tg.Swats:
    n = len(xy)
    return tg.Swats(np.array(xy, dtype=float).reshape(-1, 2),
                    np.array(heading if heading is not None else [0.0] * n, dtype=float),
                    np.array(speed if speed is not None else [0.0] * n, dtype=float))


def goals(pos: np.ndarray, sw: tg.Swats, res: np.ndarray) -> np.ndarray:
    return tg.target_goals(pos, pos.copy(), sw, res, 7.5, 100.0, 7.5, 4.0)[0]


def test_target_ignores_a_resource_out_of_sensing_range() -> None:
    pos = np.array([[50.0, 50.0]])
    goal, _ = tg.target_goals(pos, np.array([[90.0, 50.0]]), swats([]),
                              np.array([[50.0, 60.0]]), 7.5, 100.0, 7.5, 4.0)
    np.testing.assert_array_equal(goal, [[90.0, 50.0]])


def test_a_swat_closer_than_capture_range_plus_a_margin_outweighs_the_resource() -> None:
    pos = np.array([[50.0, 50.0]])
    res = np.array([[55.0, 50.0]])
    goal = goals(pos, swats([[52.0, 50.0]]), res)  # standing, 2 m away: too close
    assert goal[0, 0] < 50.0  # flees west, away from the SWAT between it and the resource


def test_a_standing_swat_out_of_capture_reach_is_no_threat() -> None:
    """Only SWATs that threaten a target make it evade (paper section II.B): one standing
    5 m away, or one 5 m away driving the other way, does not turn it from a resource."""
    pos = np.array([[50.0, 50.0]])
    res = np.array([[55.0, 50.0]])
    for sw in (swats([[50.0, 55.0]]), swats([[50.0, 55.0]], [np.pi / 2], [1.0])):
        np.testing.assert_array_equal(goals(pos, sw, res), res)


def test_a_swat_that_chases_within_the_threat_radius_is_evaded() -> None:
    pos = np.array([[50.0, 50.0]])
    res = np.array([[55.0, 50.0]])
    goal = goals(pos, swats([[50.0, 55.0]], [-np.pi / 2], [1.0]), res)  # drives south at it
    assert goal[0, 0] > 50.0 and goal[0, 1] < 50.0  # still goes, veering away
    far = goals(pos, swats([[50.0, 58.0]], [-np.pi / 2], [1.0]), res)  # 8 m: beyond 7.5 m
    np.testing.assert_array_equal(far, res)


def test_a_respawned_target_enters_where_no_swat_guards() -> None:
    rng = np.random.default_rng(4)
    swat = np.array([[0.0, 50.0], [50.0, 0.0], [100.0, 50.0]])  # three walls guarded
    poses, wps = tg.entry_poses(20, 100.0, rng, swat, 8)
    assert poses.shape == (20, 3) and wps.shape == (20, 2)
    assert np.isclose(np.minimum.reduce([poses[:, 0], poses[:, 1], 100 - poses[:, 0],
                                         100 - poses[:, 1]]), 0.0).all()  # on the border
    gap = np.hypot(*(poses[:, None, :2] - swat[None]).transpose(2, 0, 1)).min(axis=1)
    plain, _ = tg.boundary_poses(20, 100.0, np.random.default_rng(4))
    plain_gap = np.hypot(*(plain[:, None, :2] - swat[None]).transpose(2, 0, 1)).min(axis=1)
    assert gap.mean() > plain_gap.mean() + 10.0 and gap.min() > 15.0


def test_boundary_poses_enter_from_the_border() -> None:
    poses, wps = tg.boundary_poses(200, 100.0, np.random.default_rng(0))
    x, y = poses[:, 0], poses[:, 1]
    assert np.isclose(np.minimum.reduce([x, y, 100.0 - x, 100.0 - y]), 0.0).all()
    ahead = poses[:, :2] + np.stack([np.cos(poses[:, 2]), np.sin(poses[:, 2])], axis=1)
    assert ((ahead > -1e-9) & (ahead < 100.0 + 1e-9)).all()
    assert ((wps >= 0) & (wps <= 100.0)).all()


@pytest.mark.parametrize("n", [5, 400])
def test_dense_and_tree_queries_agree(n: int, monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(n)
    a, b = rng.uniform(0, 30, (n, 2)), rng.uniform(0, 30, (n + 3, 2))
    r = rng.uniform(1.0, 6.0, n)
    dense = tg.pairs_within(a, b, r), tg.nearest_within(b, a, 4.0)
    monkeypatch.setattr(tg, "BRUTE_PAIRS", 0)
    tree = tg.pairs_within(a, b, r), tg.nearest_within(b, a, 4.0)
    for x, y in zip(dense[0] + dense[1], tree[0] + tree[1]):
        np.testing.assert_allclose(x, y)
    brute = np.hypot(*(a[:, None] - b[None]).transpose(2, 0, 1)) <= r[:, None]
    assert len(dense[0][0]) == brute.sum()


def test_each_target_deciding_on_what_it_senses_equals_the_teams_rule_over_an_episode():
    """What a TARGET process computes (`decide` on its `senses` share) equals the rule on
    the whole world, bit for bit, at every step of an episode: so the world server's
    TARGET agents leave the episode `swarm sim` runs unchanged."""
    from swarm.config import load_scenario
    from swarm.episode import Episode, InProcess, run_episode
    from swarm.world import targets as tg
    from swarm.world.sim import target_ranges

    cfg = load_scenario("default").scaled(60)
    episode = Episode(cfg, 3, InProcess(cfg, "greedy_ne", 3, None, None), algo="greedy_ne",
                      steps=40)
    world = episode.world
    decided = []

    def policy(swats):
        d, size = world.n_defenders, world.cfg.world.size
        sensing, threat, close = target_ranges(world.cfg)
        pos = world.pose[d:, :2]
        want_goal, want_wp = tg.target_goals(pos, world.waypoints, swats, world.pool.pos,
                                             sensing, size, threat, close)
        goal, wps = np.empty_like(want_goal), np.empty_like(want_wp)
        for k, (ri, si) in enumerate(tg.senses(pos, swats, world.pool.pos, sensing, threat,
                                               close)):
            goal[k], wps[k] = tg.decide(world.pose[d + k], world.waypoints[k],
                                        tg.Swats(swats.xy[si], swats.heading[si],
                                                 swats.speed[si]),
                                        world.pool.pos[ri], sensing, size, threat, close)
        assert np.array_equal(goal, want_goal) and np.array_equal(wps, want_wp)
        decided.append(len(goal))
        return goal, wps

    world.target_policy = policy
    got = episode.run()
    want = run_episode(cfg, "greedy_ne", 3, steps=40)
    assert len(decided) == 40 and got.score_trace == want.score_trace
    assert got.utility == want.utility and got.captures == want.captures
