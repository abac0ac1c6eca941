"""The scenario kinds in coalition-problem/1 files: round trip and refusal of bad specs."""
from __future__ import annotations

import copy

import numpy as np
import pytest

from swarm.errors import ProblemError
from swarm.model.problem import problem_from_json, problem_to_json
from swarm.model.team import TeamUtility

SPECS = {
    "explore": {"kind": "explore", "weight": 1.0, "uncertainty": 0.75, "center": [16.5, 16.5],
                "half": 16.5, "rate": 0.42, "horizon": 20.0},
    "capture": {"kind": "capture", "value": 1.4, "evader": [50.0, 48.0], "evader_speed": 0.9,
                "size": 100.0, "rays": 32},
    "capture_time": {"kind": "capture_time", "value": 1.4, "evader": [50.0, 48.0],
                     "evader_speed": 0.9, "size": 100.0, "capture_range": 3.0, "tau": 20.0,
                     "rays": 32},
    "defend": {"kind": "defend", "value": 5.0, "center": [30.0, 70.0], "radius": 6.0,
               "arc": 6.0, "horizon": 20.0},
}


def problem(kind: str, spec: dict | None = None) -> dict:
    robots = [{"id": 10 + i, "tasks": [3], "team": "swat", "pose": [x, y, 0.0], "speed": s}
              for i, (x, y, s) in enumerate([(40.0, 40.0, 1.0), (60.0, 45.0, 1.0),
                                             (50.0, 70.0, 6.0), (20.0, 20.0, 1.2)])]
    robots.append({"id": 99, "tasks": [3]})  # no state: contributes nothing
    return {"format": "coalition-problem/1", "robots": robots,
            "tasks": [{"id": 3, "utility": SPECS[kind] if spec is None else spec}]}


@pytest.mark.parametrize("kind", sorted(SPECS))
def test_round_trip_gives_the_same_values(kind):
    p = problem_from_json(problem(kind))
    d = problem_to_json(p)
    assert d["tasks"][0]["utility"] == SPECS[kind]
    q = problem_from_json(d)
    tp, tq = TeamUtility(p), TeamUtility(q)
    for c in [(), (0,), (1,), (0, 1), (0, 1, 2), (0, 1, 2, 3, 4), (4,)]:
        assert tq.f(0, c) == tp.f(0, c)
    assert tp.f(0, (0, 1, 2, 3)) > 0.0 and tp.f(0, (4,)) == 0.0 and tp.f(0, ()) == 0.0


def _cases():
    for kind, spec in SPECS.items():
        for key in spec:
            if key != "kind":
                yield kind, ("del", key), key
        yield kind, ("set", "bogus", 1.0), "bogus"
    yield "explore", ("set", "center", "here"), "center"
    yield "explore", ("set", "center", [1.0]), "center"
    yield "explore", ("set", "uncertainty", 1.5), "uncertainty"
    yield "explore", ("set", "rate", -0.1), "rate"
    yield "explore", ("set", "half", 0.0), "half"
    yield "explore", ("set", "weight", "big"), "weight"
    yield "capture_time", ("set", "evader", [150.0, 10.0]), "evader"
    yield "capture_time", ("set", "capture_range", -1.0), "capture_range"
    yield "capture_time", ("set", "tau", 0.0), "tau"
    yield "capture", ("set", "rays", 3.5), "rays"
    yield "capture", ("set", "rays", 2), "rays"
    yield "capture", ("set", "evader", [150.0, 10.0]), "evader"
    yield "capture", ("set", "evader", [1.0, "a"]), "evader[1]"
    yield "capture", ("set", "evader_speed", True), "evader_speed"
    yield "capture", ("set", "size", -1.0), "size"
    yield "capture", ("set", "value", float("nan")), "value"
    yield "defend", ("set", "radius", 0), "radius"
    yield "defend", ("set", "arc", "wide"), "arc"
    yield "defend", ("set", "horizon", -5.0), "horizon"
    yield "defend", ("set", "value", None), "value"


@pytest.mark.parametrize("kind,edit,field", list(_cases()))
def test_malformed_spec_is_refused_naming_the_field(kind, edit, field):
    spec = copy.deepcopy(SPECS[kind])
    if edit[0] == "del":
        del spec[edit[1]]
    else:
        spec[edit[1]] = edit[2]
    with pytest.raises(ProblemError) as err:
        problem_from_json(problem(kind, spec))
    assert err.value.field == f"tasks[0].utility.{field}"


def test_empty_and_stateless_coalitions_are_zero():
    for kind in SPECS:
        p = problem_from_json(problem(kind))
        assert p.tasks[0].utility.value(np.empty(0, np.int64)) == 0.0
        assert p.tasks[0].utility.value(np.array([4])) == 0.0
