"""`swarm bench dynamic`'s curves over the episode and its paired differences."""
from __future__ import annotations

import numpy as np

from swarm.bench.dynamic import curve, paired_differences
from swarm.config import load_scenario
from swarm.episode import run_episode


def test_an_episodes_curve_ends_at_its_totals():
    ep = run_episode(load_scenario("default").scaled(24), "greedy_ne", 1, steps=23)
    c = curve(ep.utility_trace, ep.capture_trace, ep.score_trace, every=5)
    assert c["step"] == [5, 10, 15, 20, 23]
    assert c["utility"][-1] == sum(ep.utility_trace)
    assert np.isclose(c["utility"][-1], ep.utility, rtol=1e-12)
    assert c["captures"][-1] == ep.captures and c["score"][-1] == ep.score
    assert all(np.diff(c["utility"]) >= 0) and all(np.diff(c["captures"]) >= 0)


def _ep(seed: int, utility: float, captures: int) -> dict:
    return {"seed": seed, "utility": utility, "captures": captures, "score": captures}


def test_paired_differences_pair_by_seed_and_count_the_seeds_each_way():
    eps = {"nac": [_ep(0, 10.0, 5), _ep(1, 12.0, 6), _ep(2, 9.0, 4)],
           "ks2": [_ep(2, 8.0, 4), _ep(0, 11.0, 7), _ep(1, 11.0, 6)]}  # another order
    got = paired_differences(eps)["ks2"]
    assert got["seeds"] == 3
    assert np.isclose(got["utility"][0], np.mean([-1.0, 1.0, 1.0]))
    assert got["wins"]["utility"] == [2, 0, 1] and got["wins"]["captures"] == [0, 2, 1]
    lo, hi = got["utility"][1:]
    assert lo <= got["utility"][0] <= hi
    assert paired_differences({"ks2": eps["ks2"]}) == {}  # no reference, no pairs
