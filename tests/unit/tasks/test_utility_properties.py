"""The scenario utilities: >= 0, zero when empty, monotone; explore, defend and the
safe-region capture are submodular, the time-to-capture one is not (docs/tasks.md)."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm.model.utility import (
    Probabilistic,
    RobotTable,
    SizeTable,
    Utility,
    WeightedCap,
    batch_values,
    batch_values_many,
)
from swarm.tasks.apollonius import (
    apollonius_disc,
    capture_time_estimate,
    disc_exit,
    escape_directions,
    safe_region_far_point,
    workspace_exit,
)
from swarm.tasks.capture import make_capture, make_capture_time
from swarm.tasks.defend import defenders_needed, make_defend, ring_radius
from swarm.tasks.explore import make_explore, sweep_rate

TOL = 1e-9
SIZE = 100.0


def table(pos: np.ndarray, speed: np.ndarray) -> RobotTable:
    n = len(pos)
    return RobotTable(np.arange(n, dtype=np.int64), pos, np.zeros(n), speed)


coords = st.floats(0.0, SIZE, allow_nan=False)
points = st.tuples(coords, coords)


@st.composite
def robots(draw, lo_speed: float = 0.3, hi_speed: float = 8.0):
    n = draw(st.integers(2, 7))
    pos = np.array(draw(st.lists(points, min_size=n, max_size=n)))
    speed = np.array(draw(st.lists(st.floats(lo_speed, hi_speed), min_size=n, max_size=n)))
    return table(pos, speed)


@st.composite
def nested(draw, n: int):
    """(A, B, i) with A subset of B and i not in B, as sorted index arrays."""
    order = draw(st.permutations(range(n)))
    b = draw(st.integers(0, n - 1))
    a = draw(st.integers(0, b))
    return np.sort(order[:a]), np.sort(order[:b]), order[b]


@st.composite
def utilities(draw):
    tab = draw(robots())
    kind = draw(st.sampled_from(["explore", "capture", "defend"]))
    if kind == "explore":
        u = make_explore(draw(st.floats(0.0, 5.0)), draw(st.floats(0.0, 1.0)), draw(points),
                         draw(st.floats(1.0, 30.0)), draw(st.floats(0.0, 1.0)),
                         draw(st.floats(1.0, 60.0)), tab)
    elif kind == "capture":
        u = make_capture(draw(st.floats(0.0, 3.0)), draw(points), draw(st.floats(0.1, 1.5)),
                         SIZE, tab, draw(st.integers(4, 48)))
    else:
        u = make_defend(draw(st.floats(0.0, 20.0)), draw(points), draw(st.floats(0.5, 20.0)),
                        draw(st.floats(0.5, 10.0)), draw(st.floats(1.0, 60.0)), tab)
    return u, len(tab.ids)


def _with(members: np.ndarray, i: int) -> np.ndarray:
    return np.sort(np.append(members, i)).astype(np.int64)


@settings(max_examples=300, deadline=None)
@given(utilities(), st.data())
def test_nonnegative_zero_empty_monotone_submodular(ui, data):
    u, n = ui
    a, b, i = data.draw(nested(n))
    assert u.value(np.empty(0, dtype=np.int64)) == 0.0
    fa, fb, fai, fbi = (u.value(x) for x in (a, b, _with(a, i), _with(b, i)))
    assert min(fa, fb, fai, fbi) >= 0.0
    assert fa <= fb + TOL and fb <= fbi + TOL  # monotone
    assert fai - fa >= fbi - fb - TOL  # diminishing returns


@st.composite
def capture_times(draw):
    tab = draw(robots())
    u = make_capture_time(draw(st.floats(0.0, 3.0)), draw(points), draw(st.floats(0.1, 1.5)),
                          SIZE, draw(st.floats(0.0, 5.0)), draw(st.floats(1.0, 60.0)), tab)
    return u, len(tab.ids)


@settings(max_examples=300, deadline=None)
@given(capture_times(), st.data())
def test_capture_time_is_nonnegative_zero_empty_monotone(ui, data):
    u, n = ui
    a, b, i = data.draw(nested(n))
    assert u.value(np.empty(0, dtype=np.int64)) == 0.0
    fa, fb, fbi = (u.value(x) for x in (a, b, _with(b, i)))
    assert min(fa, fb, fbi) >= 0.0
    assert fa <= fb + TOL and fb <= fbi + TOL  # monotone
    assert fbi <= u.v + TOL  # at most the value of a capture now


@settings(max_examples=200, deadline=None)
@given(robots(), points, st.booleans(), st.data())
def test_a_capture_utility_told_its_robots_gives_the_same_bits(tab, e, timed, data):
    """`expect` (the problem's capable set) only batches the per-robot rows: every value,
    of expected robots and of others, is the one computed robot by robot."""
    def make():
        if timed:
            return make_capture_time(1.5, e, 0.9, SIZE, 3.0, 20.0, tab)
        return make_capture(1.5, e, 0.9, SIZE, tab, 32)
    n = len(tab.ids)
    plain, told = make(), make()
    told.expect(np.array(sorted(data.draw(st.sets(st.integers(0, n - 1)))), dtype=np.int64))
    for _ in range(4):
        members = np.array(sorted(data.draw(st.sets(st.integers(0, n - 1), max_size=4))),
                           dtype=np.int64)
        assert told.value(members) == plain.value(members)
        assert np.array_equal(told.rows(members), plain.rows(members))


def test_capture_time_rewards_enclosure_more_than_the_sum_of_its_parts():
    """Two pursuers on opposite sides enclose the target: together they are worth more
    than the two alone added up (complementarity; the safe-region utility is submodular and
    cannot say this)."""
    e = (50.0, 50.0)
    pos = np.array([[50.0, 40.0], [50.0, 60.0]])
    u = make_capture_time(1.0, e, 0.9, SIZE, 3.0, 20.0, table(pos, np.ones(2)))
    one, other, both = (u.value(np.array(m)) for m in ([0], [1], [0, 1]))
    assert both > one + other + 0.1
    assert u.time_to_capture(np.array([0, 1])) < 0.5 * u.time_to_capture(np.array([0]))
    s = make_capture(1.0, e, 0.9, SIZE, table(pos, np.ones(2)), 32)
    assert s.value(np.array([0, 1])) <= s.value(np.array([0])) + s.value(np.array([1]))


def test_capture_time_is_zero_seconds_within_capture_range_and_inf_without_speed():
    pos = np.array([[52.0, 50.0], [70.0, 50.0]])
    u = make_capture_time(1.5, (50.0, 50.0), 0.9, SIZE, 3.0, 20.0,
                          table(pos, np.array([1.0, 0.8])))
    assert u.time_to_capture(np.array([0])) == 0.0 and u.value(np.array([0])) == 1.5
    assert u.time_to_capture(np.array([1])) == np.inf and u.value(np.array([1])) == 0.0


@settings(max_examples=100, deadline=None)
@given(points, points, st.floats(1.05, 5.0), st.floats(0.1, 1.0))
def test_ray_exits_lie_on_the_apollonius_circle(e, p, v_p, v_e):
    e, p = np.array(e), np.array(p)
    if np.hypot(*(p - e)) < 1e-3:
        return
    dirs = escape_directions(16)
    t = disc_exit(e, v_e, p[None], np.array([v_p]), dirs)[0]
    x = e + t[:, None] * dirs
    # the evader and the pursuer reach every exit point at the same time
    assert np.allclose(np.hypot(*(x - e).T) / v_e, np.hypot(*(x - p).T) / v_p, rtol=1e-7)
    c, r = apollonius_disc(p, v_p, e, v_e)
    assert np.allclose(np.hypot(*(x - c).T), r, rtol=1e-7)


def test_pursuers_from_different_sides_are_worth_more():
    e = np.array([50.0, 50.0])
    spread = e + 15.0 * np.array([[np.cos(a), np.sin(a)] for a in (0.0, 2.1, 4.2)])
    one_side = e + 15.0 * np.array([[np.cos(a), np.sin(a)] for a in (-0.2, 0.0, 0.2)])
    pos = np.vstack([spread, one_side])
    u = make_capture(1.0, tuple(e), 0.9, SIZE, table(pos, np.ones(6)), 32)
    assert u.value(np.array([0, 1, 2])) > u.value(np.array([3, 4, 5])) + 0.1
    t = [capture_time_estimate(e, 0.9, pos[i], np.ones(3), SIZE) for i in ([0, 1, 2], [3, 4, 5])]
    assert t[0] < t[1]


def test_capture_ignores_pursuers_that_are_not_faster():
    pos = np.array([[40.0, 50.0], [60.0, 50.0]])
    u = make_capture(1.0, (50.0, 50.0), 0.9, SIZE, table(pos, np.array([0.9, 0.5])), 32)
    assert u.value(np.array([0, 1])) == 0.0


def safe_extent(e: np.ndarray, v_e: float, pos: np.ndarray, speed: np.ndarray, size: float,
                dirs: np.ndarray) -> np.ndarray:
    """(n,) how far the evader runs along each direction before a pursuer's disc or the
    border: the safe region, sampled densely."""
    t_ws = workspace_exit(e, dirs, size)
    if len(pos) == 0:
        return t_ws
    return np.minimum(np.min(disc_exit(e, v_e, pos, speed, dirs), axis=0), t_ws)


def test_far_point_is_the_farthest_point_of_the_safe_region():
    rng = np.random.default_rng(3)
    dirs = escape_directions(3600)
    for _ in range(30):
        e = rng.uniform(10.0, 90.0, 2)
        pos = rng.uniform(0.0, SIZE, (rng.integers(1, 5), 2))
        speed = rng.uniform(1.0, 2.0, len(pos))
        far = safe_region_far_point(e, 0.9, pos, speed, SIZE)
        dense = safe_extent(e, 0.9, pos, speed, SIZE, dirs).max()
        d = float(np.hypot(*(far - e)))
        assert dense - 1e-6 <= d <= dense + 2.0 * d * (2.0 * np.pi / len(dirs))  # sampling
        t = capture_time_estimate(e, 0.9, pos, speed, SIZE)
        assert t == pytest.approx(np.hypot(*(far - e)) / 0.9)


def test_capture_time_estimate_is_not_submodular():
    """Why the utility uses the mean over escape directions: the worst direction's time
    gains more from a second pursuer once a first one covers the other side."""
    e = np.array([50.0, 50.0])
    pos = np.array([[50.0, 40.0], [50.0, 60.0]])
    v = np.ones(2)

    def gain(members: list[int]) -> float:
        idx = np.array(members, dtype=np.int64)
        return -capture_time_estimate(e, 0.9, pos[idx], v[idx], SIZE)

    base = gain([])
    # adding pursuer 1 helps more after pursuer 0 than alone: supermodular here
    assert gain([0, 1]) - gain([0]) > gain([1]) - base + 1.0


def test_explore_formula():
    pos = np.array([[10.0, 10.0], [60.0, 10.0]])
    u = make_explore(2.0, 0.5, (10.0, 10.0), 5.0, 0.4, 20.0, table(pos, np.array([5.0, 5.0])))
    q1 = 0.4 * np.exp(-(45.0 / 5.0) / 20.0)
    assert u.value(np.array([0])) == pytest.approx(1.0 * 0.4)
    assert u.value(np.array([0, 1])) == pytest.approx(1.0 * (1 - 0.6 * (1 - q1)))
    assert 0.0 < sweep_rate(10.0, 6.0, 5.0, 100.0 / 6) < 1.0


def test_defend_formula():
    r = ring_radius(0.75, 3.0)
    assert r >= 6.0 and defenders_needed(r, 6.0) == 7
    pos = np.array([[50.0 + r, 50.0], [50.0, 50.0 + r + 20.0]])
    u = make_defend(7.0, (50.0, 50.0), r, 6.0, 20.0, table(pos, np.ones(2)))
    assert u.value(np.array([0])) == pytest.approx(1.0)
    assert u.value(np.array([0, 1])) == pytest.approx(1.0 + np.exp(-1.0))


@st.composite
def generic_utilities(draw):
    """The generic kinds of swarm.model.utility, on n robots."""
    n = draw(st.integers(2, 7))
    kind = draw(st.sampled_from(["probabilistic", "size_table", "weighted_cap"]))
    unit = st.floats(0.0, 1.0)
    if kind == "probabilistic":
        u: Utility = Probabilistic(draw(st.floats(0.0, 5.0)),
                                   np.array(draw(st.lists(unit, min_size=n, max_size=n))))
    elif kind == "size_table":
        rest = draw(st.lists(st.floats(0.0, 10.0), min_size=1, max_size=5))
        u = SizeTable((0.0, *sorted(rest)))
    else:
        u = WeightedCap(draw(st.floats(0.0, 5.0)), draw(st.floats(0.1, 4.0)),
                        np.array(draw(st.lists(unit, min_size=n, max_size=n))))
    return u, n


class _ValueOnly:
    """A user kind with no vectorised form: batch_values falls back to `value`."""

    kind = "value_only"

    def __init__(self, w: np.ndarray) -> None:
        self.w, self.calls = w, 0

    def value(self, members: np.ndarray) -> float:
        self.calls += 1
        return float(np.sqrt(self.w[members].sum()))

    def to_json(self, robots: RobotTable) -> dict[str, float]:
        return {}


@settings(max_examples=300, deadline=None)
@given(st.one_of(utilities(), capture_times(), generic_utilities()), st.data())
def test_batch_values_equals_value_on_every_row(ui, data):
    """Every kind's vectorised `values` (what NAC's features are computed with) is `value`
    row by row, up to rounding; an empty row is 0."""
    u, n = ui
    size = data.draw(st.integers(1, n))
    pool = np.sort(np.array(data.draw(st.permutations(range(n)))[:size], dtype=np.int64))
    masks = np.array(data.draw(st.lists(st.lists(st.booleans(), min_size=size, max_size=size),
                                        min_size=1, max_size=12)), dtype=bool)
    assert hasattr(u, "values")
    got = batch_values(u, pool, masks)
    want = [u.value(pool[row]) if row.any() else 0.0 for row in masks]
    assert got.shape == (len(masks),) and got.dtype == np.float64
    assert np.allclose(got, want, rtol=1e-12, atol=1e-12)


def test_batch_values_falls_back_to_value_for_a_kind_without_values():
    u = _ValueOnly(np.array([1.0, 4.0, 9.0]))
    masks = np.array([[True, False, True], [False, False, False], [True, True, True]])
    got = batch_values(u, np.array([0, 1, 2]), masks)
    assert got.tolist() == [np.sqrt(10.0), 0.0, np.sqrt(14.0)]
    assert u.calls == 2  # the empty row is not evaluated


@st.composite
def _request(draw, ui):
    u, n = ui
    size = draw(st.integers(1, n))
    pool = np.sort(np.array(draw(st.permutations(range(n)))[:size], dtype=np.int64))
    masks = np.array(draw(st.lists(st.lists(st.booleans(), min_size=size, max_size=size),
                                   min_size=1, max_size=8)), dtype=bool)
    return u, pool, masks


@settings(max_examples=150, deadline=None)
@given(st.lists(st.one_of(utilities(), capture_times(), capture_times(), generic_utilities())
                .flatmap(_request), min_size=1, max_size=6))
def test_batch_values_many_gives_each_requests_batch_values_bit_for_bit(requests):
    """NAC's features evaluate every task at once (one `exp` over all the time-to-capture
    tasks): the values are those of one call per request, to the last bit."""
    requests.append((_ValueOnly(np.array([1.0, 4.0, 9.0])), np.array([0, 2]),
                     np.array([[True, True], [False, False]])))
    got = batch_values_many(requests)
    assert len(got) == len(requests)
    for (u, pool, masks), g in zip(requests, got, strict=True):
        assert g.dtype == np.float64 and g.tobytes() == batch_values(u, pool, masks).tobytes()
    assert got[-1].tolist() == [np.sqrt(10.0), 0.0]
    assert batch_values_many([]) == []
