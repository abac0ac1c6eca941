"""World: determinism, unicycle limits, capture and respawn, take, the resource stream."""
from __future__ import annotations

import math

import numpy as np
import pytest

from swarm.config import ScenarioCfg, load_scenario
from swarm.world.kinematics import wrap_angle
from swarm.world.sim import SCOUT, SWAT, TARGET, World


def small_world(seed: int = 0, swat: int = 1, scout: int = 1, target: int = 1) -> World:
    """A world with the robots parked far apart in corners, to be placed by the test."""
    w = World(load_scenario("default").with_counts(swat, scout, target), seed)
    w.pose[:, :2] = [2.0, 2.0]
    w.pose[w.n_defenders:, :2] = [98.0, 98.0]
    w.waypoints[:] = [98.0, 98.0]
    return w


def random_commands(w: World, rng: np.random.Generator) -> np.ndarray:
    v = rng.uniform(-1.0, 10.0, w.n_defenders)
    return np.stack([v, rng.uniform(-5.0, 5.0, w.n_defenders)], axis=1)


def run(cfg: ScenarioCfg, seed: int, steps: int, cmd_seed: int = 7) -> World:
    w, rng = World(cfg, seed), np.random.default_rng(cmd_seed)
    for _ in range(steps):
        w.step(random_commands(w, rng))
    return w


def test_same_seed_same_state_and_different_seed_differs() -> None:
    cfg = load_scenario("default")
    a, b, c = run(cfg, 3, 50), run(cfg, 3, 50), run(cfg, 4, 50)
    assert a.state_digest() == b.state_digest()
    assert a.state_digest() != c.state_digest()
    assert a.score() == b.score()


def test_resource_stream_does_not_depend_on_the_defenders() -> None:
    cfg = load_scenario("default")
    a, b = run(cfg, 5, 30, cmd_seed=1), run(cfg, 5, 30, cmd_seed=2)
    np.testing.assert_array_equal(a.mixture.means, b.mixture.means)
    common, ia, ib = np.intersect1d(a.pool.ids, b.pool.ids, return_indices=True)
    assert len(common) > 0
    np.testing.assert_array_equal(a.pool.pos[ia], b.pool.pos[ib])


def test_ids_teams_and_initial_placement() -> None:
    cfg = load_scenario("default")
    w = World(cfg, 0)
    s, o = cfg.swat.count, cfg.scout.count
    assert (w.team[:s] == SWAT).all() and (w.team[s:s + o] == SCOUT).all()
    assert (w.team[s + o:] == TARGET).all()
    np.testing.assert_array_equal(w.target_ids, np.arange(s + o, w.n_robots))
    xy = w.pose[s + o:, :2]
    on_border = np.isclose(xy, 0.0) | np.isclose(xy, cfg.world.size)
    assert on_border.any(axis=1).all()
    assert ((w.pose[:, :2] >= 0) & (w.pose[:, :2] <= cfg.world.size)).all()


def test_unicycle_limits_hold_for_every_robot() -> None:
    cfg = load_scenario("default")
    w, rng = World(cfg, 1), np.random.default_rng(0)
    for _ in range(20):
        before, ids_before = w.pose.copy(), w.target_ids.copy()
        w.step(random_commands(w, rng))
        same = np.ones(w.n_robots, dtype=bool)
        same[w.n_defenders:] = w.target_ids == ids_before  # respawned targets jump
        moved = np.hypot(*(w.pose[:, :2] - before[:, :2]).T)
        turned = np.abs(wrap_angle(w.pose[:, 2] - before[:, 2]))
        dt = cfg.world.dt
        # 1e-6: unicycle_step loses ~1e-8 m to cancellation when |omega| is just above 1e-9
        assert (moved[same] <= w.speed[same] * dt + 1e-6).all()
        assert (turned[same] <= w.turn_rate[same] * dt + 1e-9).all()
        assert ((w.pose[:, :2] >= 0) & (w.pose[:, :2] <= cfg.world.size)).all()


def test_step_rejects_a_wrong_command_shape() -> None:
    w = small_world()
    with pytest.raises(ValueError, match="shape"):
        w.step(np.zeros((3, 2)))


@pytest.mark.parametrize(("gap", "caught"), [(2.5, True), (3.5, False)])
def test_capture_within_range_only(gap: float, caught: bool) -> None:
    w = small_world()
    w.pose[0] = [50.0, 50.0, 0.0]
    w.pose[2] = [50.0 + gap, 50.0, 0.0]
    ev = w.step(np.zeros((2, 2)))
    assert ev.captures == int(caught) and w.score().captures == int(caught)
    if caught:
        assert ev.captured_ids.tolist() == [2] and ev.captor_ids.tolist() == [0]
        assert ev.spawned_ids.tolist() == [3] and w.target_ids.tolist() == [3]
        x, y = w.pose[2, :2]
        assert min(x, y, 100.0 - x, 100.0 - y) <= 1.0  # entered at the border this step


def test_population_constant_and_new_ids_fresh() -> None:
    cfg = load_scenario("default")
    w, rng = World(cfg, 2), np.random.default_rng(3)
    seen: set[int] = set(w.target_ids.tolist())
    for _ in range(40):
        ev = w.step(random_commands(w, rng))
        assert len(w.target_ids) == cfg.target.count == len(set(w.target_ids.tolist()))
        assert not set(ev.spawned_ids.tolist()) & seen
        assert not set(ev.captured_ids.tolist()) & set(w.target_ids.tolist())
        seen |= set(ev.spawned_ids.tolist())
    assert w.captures > 0 and w.captures == len(seen) - cfg.target.count


def test_target_takes_a_resource_within_range() -> None:
    w = small_world()
    w.pose[2] = [50.0, 50.0, 0.0]
    w.pool.add(np.array([[51.9, 50.0], [60.0, 80.0]]))
    ev = w.step(np.zeros((2, 2)))
    assert ev.taken == 1 and w.score().taken == 1
    assert w.pool.ids.tolist() == [1] and w.score().preserved == 1


def test_resource_count_is_due_minus_taken() -> None:
    cfg = load_scenario("default")
    w, rng = World(cfg, 4), np.random.default_rng(0)
    for _ in range(60):
        w.step(random_commands(w, rng))
        due = math.floor(w.time / cfg.resources.period)
        assert w.pool.generated == due
        assert len(w.pool) == due - w.taken == w.score().preserved
    s = w.score()
    assert s.score == s.captures - s.taken


def test_mixture_is_inside_the_margins() -> None:
    cfg = load_scenario("default")
    for seed in range(5):
        mix = World(cfg, seed).mixture
        m = cfg.resources.margin
        assert ((mix.means >= m) & (mix.means <= cfg.world.size - m)).all()
        assert mix.weights.shape == (cfg.resources.clusters,)
        assert math.isclose(mix.weights.sum(), 1.0)


def test_observe_reports_exactly_what_is_in_range() -> None:
    cfg = load_scenario("default")
    w = run(cfg, 6, 30)
    obs = w.observe()
    d = w.n_defenders
    tpos = w.pose[d:, :2]
    for i in range(d):
        dist = np.hypot(*(tpos - w.pose[i, :2]).T)
        truth = w.target_ids[dist <= w.sensing[i]]
        assert sorted(obs.target_ids[obs.target_by == i].tolist()) == sorted(truth.tolist())
        rdist = np.hypot(*(w.pool.pos - w.pose[i, :2]).T)
        truth = w.pool.ids[rdist <= w.sensing[i]]
        assert sorted(obs.resource_ids[obs.resource_by == i].tolist()) == sorted(truth.tolist())
    assert len(obs.target_by) > 0


def test_observation_subset_keeps_only_those_sensors() -> None:
    w = run(load_scenario("default"), 6, 10)
    obs = w.observe()
    sub = obs.subset(np.array([0, 1]))
    assert sub.sensors.sum() == 2 and len(sub.ids) == len(obs.ids)
    assert set(sub.target_by.tolist()) <= {0, 1}
    np.testing.assert_array_equal(sub.target_ids[sub.target_by == 0],
                                  obs.target_ids[obs.target_by == 0])
