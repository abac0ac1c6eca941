"""`swarm bench accel` on a small scene: what it records and how it judges it."""
from __future__ import annotations

import json

import numpy as np
import pytest

from swarm.bench import accel
from swarm.bench.harness import bootstrap
from swarm.coalition.klabel import K_LEVELS, k_labels
from swarm.config import load_scenario
from swarm.model.team import TeamUtility

METHODS = ("ks1", "ks2", "ks1_nu0", "nac", "nac_head", "hgan", "greedy_ne",
           "oracle_counterfactual")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("accel")
    data = accel.run_accel(METHODS, seeds=[20], steps=12, rounds=6, per_seed=4, quick=True,
                           out_dir=out)
    return data, out


def test_every_trigger_is_solved_by_every_method_from_its_real_start(run):
    data, out = run
    assert 1 <= len(data["triggers"]) <= 4
    for t in data["triggers"]:
        assert set(t["runs"]) == set(METHODS)
        for m, r in t["runs"].items():
            assert len(r["best"]) == len(r["executed"]) == len(r["messages"]) == 7
            assert np.all(np.diff(r["best"]) >= 0), m  # the anytime figure never falls
            assert np.all(np.diff(r["messages"]) >= 0), m
            assert r["best"][0] == r["executed"][0]  # round 0: the method's own start
        # KS1 from the previous solution starts where the episode left the team; the
        # methods from nu0 all start at nu0's utility, and NAC at the better of the two
        assert t["runs"]["ks1"]["executed"][0] == t["start"]
        nu0 = t["runs"]["ks1_nu0"]["executed"][0]
        assert t["runs"]["hgan"]["executed"][0] == nu0
        assert t["runs"]["nac"]["executed"][0] == max(nu0, t["start"])
        assert t["runs"]["nac_head"]["executed"][0] == t["runs"]["nac"]["executed"][0]
    written = json.loads((out / "accel.json").read_text())
    assert written["summary"] == data["summary"]
    assert (out / "accel.png").stat().st_size > 0 and (out / "accel.md").read_text()


def test_the_summary_judges_against_the_best_known(run):
    data, _ = run
    s = data["summary"]["methods"]
    for m, row in s.items():
        assert 0.0 <= row["reached"] <= 1.0
        for key, v in row.items():
            if key.startswith(("best@", "executed@")):
                assert v <= 1.0 + 1e-12, (m, key)  # nothing beats the best known
    assert "nac_minus_executed@2" not in s["nac"]
    lo_hi = s["ks1"]["nac_minus_executed@5"]
    assert lo_hi[1] <= lo_hi[0] <= lo_hi[2]


def test_the_oracles_run_from_nu0_with_the_training_labels():
    cfg = load_scenario("default").scaled(24)
    (_, problem), *_ = accel.triggers_of(cfg, 20, 12)
    team = TeamUtility(problem)
    c = cfg.coordination
    lab = k_labels(problem, team, problem.initial, rounds=c.rounds, budget=c.chains_per_round)
    for method, name in accel.ORACLES.items():
        res, start = accel.run_method(method, problem, cfg, 7, 5)
        assert res.extra["k"] == (lab.of(name).tolist() if len(set(lab.of(name))) > 1
                                  else int(lab.of(name)[0]))
        assert set(np.atleast_1d(res.extra["k"]).tolist()) <= set(K_LEVELS)
        # the oracles start where KS1 from nu0 does: only the budgets differ
        assert np.array_equal(start, accel.run_method("ks1_nu0", problem, cfg, 7, 1)[1])


def test_the_bootstrap_interval_holds_the_statistic_and_excludes_zero_for_a_clear_shift():
    diff = np.full(50, 0.3) + np.linspace(-0.05, 0.05, 50)
    s, lo, hi = bootstrap(diff)
    assert lo <= s <= hi and lo > 0
    s, lo, hi = bootstrap(np.linspace(-1, 1, 51))
    assert lo < 0 < hi


def test_accel_runs_of_different_methods_merge_into_the_one_run(run, tmp_path):
    from swarm.errors import SwarmError

    data, _ = run
    a = accel.run_accel(METHODS[:3], seeds=[20], steps=12, rounds=6, per_seed=4, quick=True,
                        out_dir=tmp_path / "a")
    b = accel.run_accel(METHODS[3:], seeds=[20], steps=12, rounds=6, per_seed=4, quick=True,
                        out_dir=tmp_path / "b")
    merged = accel.write_accel(accel.merge_accel([a, b]), tmp_path / "m")
    for got, want in zip(merged["triggers"], data["triggers"], strict=True):
        for m in METHODS:  # the same episodes and solves: equal but for the wall clock
            assert {k: v for k, v in got["runs"][m].items() if k != "wall_s"} == \
                {k: v for k, v in want["runs"][m].items() if k != "wall_s"}
    assert merged["summary"] == data["summary"]
    with pytest.raises(SwarmError, match="in two of the runs"):
        accel.merge_accel([a, a])
    fewer = accel.run_accel(METHODS[3:4], seeds=[20], steps=12, rounds=6, per_seed=2,
                            quick=True, out_dir=tmp_path / "c")
    with pytest.raises(SwarmError, match="same triggers"):
        accel.merge_accel([a, fewer])
