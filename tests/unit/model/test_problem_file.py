"""The coalition-problem/1 format: round trip and refusal of malformed files."""
from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from swarm.errors import ProblemError
from swarm.model.problem import load_problem, problem_from_json, problem_to_json, save_problem
from swarm.model.team import TeamUtility

EXAMPLE = {
    "format": "coalition-problem/1",
    "robots": [{"id": 0, "tasks": [0, 2], "k": 2}, {"id": 1, "tasks": [0, 1, 2], "k": 3}],
    "tasks": [
        {"id": 0, "utility": {"kind": "probabilistic", "value": 10.0, "p": {"0": 0.3, "1": 0.5}}},
        {"id": 1, "utility": {"kind": "size_table", "table": [0.0, 4.0, 7.0, 9.0]}},
        {"id": 2, "utility": {"kind": "weighted_cap", "value": 8.0, "cap": 1.5,
                              "w": {"0": 1.0, "1": 0.7}}}],
    "comm": [[0, 1]],
    "initial": {"0": -1, "1": 0},
}


def test_example_utilities_match_the_formulas():
    p = problem_from_json(EXAMPLE)
    team = TeamUtility(p)
    assert team.f(0, (0, 1)) == pytest.approx(10.0 * (1 - 0.7 * 0.5))
    assert team.f(1, (0, 1)) == 7.0 and team.f(1, ()) == 0.0
    assert team.f(2, (0, 1)) == pytest.approx(8.0)
    assert team.f(2, (1,)) == pytest.approx(8.0 * 0.7 / 1.5)
    assert team.rho(p.initial) == pytest.approx(5.0 / 3)


def test_round_trip(tmp_path):
    p = problem_from_json(EXAMPLE)
    path = tmp_path / "p.json"
    save_problem(p, path)
    q = load_problem(path)
    assert problem_to_json(q) == problem_to_json(p)
    a = np.array([2, 1])
    assert TeamUtility(q).rho(a) == TeamUtility(p).rho(a)


def test_comm_absent_means_complete_graph():
    d = copy.deepcopy(EXAMPLE)
    del d["comm"]
    p = problem_from_json(d)
    assert p.complete and p.neighbours == ((1,), (0,))


def _broken(edit):
    d = copy.deepcopy(EXAMPLE)
    edit(d)
    return d


CASES = [
    ("missing field", lambda d: d.pop("tasks"), "tasks"),
    ("wrong type", lambda d: d["robots"][0].update(k="two"), "robots[0].k"),
    ("unknown task id", lambda d: d["robots"][1]["tasks"].append(7), "robots[1].tasks[3]"),
    ("duplicate robot id", lambda d: d["robots"][1].update(id=0), "robots[1].id"),
    ("duplicate task id", lambda d: d["tasks"][2].update(id=1), "tasks[2].id"),
    ("negative k", lambda d: d["robots"][0].update(k=-1), "robots[0].k"),
    ("unknown utility kind", lambda d: d["tasks"][0]["utility"].update(kind="magic"),
     "tasks[0].utility.kind"),
    ("probability above 1", lambda d: d["tasks"][0]["utility"]["p"].update({"0": 1.5}),
     "tasks[0].utility.p.0"),
    ("unknown robot in comm", lambda d: d["comm"].append([0, 9]), "comm[1][1]"),
    ("initial task not capable", lambda d: d["initial"].update({"0": 1}), "initial.0"),
    ("wrong format", lambda d: d.update(format="coalition-problem/2"), "format"),
    ("unknown top-level field", lambda d: d.update(extra=1), "extra"),
    ("robot missing tasks", lambda d: d["robots"][0].pop("tasks"), "robots[0].tasks"),
]


@pytest.mark.parametrize("name,edit,field", CASES, ids=[c[0] for c in CASES])
def test_malformed_is_refused_naming_the_field(name, edit, field):
    with pytest.raises(ProblemError) as exc:
        problem_from_json(_broken(edit))
    assert exc.value.field == field, str(exc.value)


def test_not_json_is_refused(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text("{not json")
    with pytest.raises(ProblemError, match="not valid JSON"):
        load_problem(path)
    path.write_text(json.dumps([1, 2]))
    with pytest.raises(ProblemError, match="must be an object"):
        load_problem(path)
