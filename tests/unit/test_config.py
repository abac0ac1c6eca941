"""Scenarios as data: shipped TOML files load; bad keys are refused by name."""
from __future__ import annotations

import pytest

from swarm.config import load_scenario, scenario_names
from swarm.errors import ConfigError


def test_shipped_scenarios():
    assert scenario_names() == ["case1", "case2", "case3", "case4", "default", "lab11"]
    d = load_scenario("default")
    assert (d.swat.count, d.scout.count, d.target.count) == (100, 20, 50)
    assert (d.swat.speed, d.scout.speed, d.target.speed) == (1.0, 6.0, 0.9)
    assert (d.swat.sensing, d.scout.sensing) == (5.0, 10.0)
    assert (d.ranges.capture, d.ranges.take, d.swat.comm_range) == (3.0, 2.0, 20.0)
    assert (d.resources.period, d.resources.clusters, d.resources.std) == (5.0, 3, 0.75)
    assert (d.coordination.period, d.coordination.rounds, d.world.steps) == (5, 20, 200)
    counts = {n: (load_scenario(n).swat.count, load_scenario(n).target.count)
              for n in ("case1", "case2", "case3", "case4")}
    assert counts == {"case1": (40, 20), "case2": (40, 100), "case3": (150, 100),
                      "case4": (150, 20)}


def test_scenario_by_path(tmp_path):
    text = (load_scenario.__globals__["SCENARIO_DIR"] / "default.toml").read_text()
    path = tmp_path / "mine.toml"
    path.write_text(text.replace("count = 100", "count = 7"))
    assert load_scenario(str(path)).swat.count == 7


def test_what_a_realtime_robot_executes_between_rounds_is_a_scenario_key(tmp_path):
    assert load_scenario("default").coordination.between == "anytime"
    text = (load_scenario.__globals__["SCENARIO_DIR"] / "default.toml").read_text()
    path = tmp_path / "hold.toml"
    path.write_text(text.replace('between = "anytime"', 'between = "hold"'))
    assert load_scenario(str(path)).coordination.between == "hold"


@pytest.mark.parametrize("edit,key", [
    (lambda t: t.replace("[swat]\n", "[swat]\nspeeed = 2.0\n"), "swat.speeed"),
    (lambda t: t.replace("count = 100", 'count = "many"'), "swat.count"),
    (lambda t: t.replace("std = 0.75", "std = -1.0"), "resources.std"),
    (lambda t: t + "\n[bogus]\nx = 1\n", "bogus"),
    (lambda t: t.replace('between = "anytime"', 'between = "later"'), "coordination.between"),
])
def test_bad_keys_refused_by_name(tmp_path, edit, key):
    text = (load_scenario.__globals__["SCENARIO_DIR"] / "default.toml").read_text()
    path = tmp_path / "bad.toml"
    path.write_text(edit(text))
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_scenario(str(path))


def test_unknown_scenario_name():
    with pytest.raises(ConfigError, match="unknown scenario 'nope'"):
        load_scenario("nope")


def test_scaled_keeps_the_mix():
    c = load_scenario("default").scaled(12)
    assert c.swat.count + c.scout.count + c.target.count == 12
    assert c.swat.count > c.target.count > 0 and c.scout.count >= 1


def test_a_directory_named_like_a_scenario_does_not_hide_it(tmp_path, monkeypatch):
    (tmp_path / "lab11").mkdir()  # e.g. a run directory
    monkeypatch.chdir(tmp_path)
    lab = load_scenario("lab11")
    assert (lab.swat.count, lab.scout.count, lab.target.count) == (6, 3, 2)  # the paper's
    assert (lab.world.size, lab.world.steps) == (10.0, 130)


@pytest.mark.parametrize("robots", [40, 80, 120, 340])
def test_constant_density_scales_the_territory_and_what_lives_in_it(robots):
    base = load_scenario("default")
    fixed, c = base.scaled(robots), base.scaled(robots, "constant")
    assert (c.swat, c.scout, c.target) == (fixed.swat, fixed.scout, fixed.target)
    assert fixed.world.size == base.world.size
    area = (c.world.size / base.world.size) ** 2
    assert area == pytest.approx(robots / 170)
    # robots per square metre as in the paper's scene, resources arriving per square
    # metre and second too; clusters and regions per area up to rounding to whole ones
    assert robots / c.world.size ** 2 == pytest.approx(170 / base.world.size ** 2)
    assert 1 / (c.resources.period * c.world.size ** 2) == pytest.approx(
        1 / (base.resources.period * base.world.size ** 2))
    assert c.resources.clusters == max(1, round(3 * robots / 170))
    assert c.world.regions == max(1, round(3 * (robots / 170) ** 0.5))
    assert 2 * c.resources.margin < c.world.size


def test_constant_density_at_the_scenarios_own_count_is_the_scenario():
    base = load_scenario("default")
    assert base.scaled(170, "constant") == base.scaled(170) == base
    with pytest.raises(ConfigError, match="density must be one of fixed, constant"):
        base.scaled(40, "sparse")
