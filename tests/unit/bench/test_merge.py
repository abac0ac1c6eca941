"""`swarm bench merge`: runs that hold different methods (or novel cases) make the table one
run of them all would make, but for the wall-clock fields."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from swarm.bench import dynamic
from swarm.bench.harness import merge_owners
from swarm.cli import main
from swarm.errors import SwarmError


def _run(tmp: Path, name: str, *args: str) -> dict[str, Any]:
    out = tmp / name
    assert main(["bench", *args, "--quick", "--seeds", "0,1", "--steps", "8", "--jobs", "1",
                 "--out", str(out)]) == 0
    return json.loads((out / f"{args[0]}.json").read_text())


def test_merged_dynamic_runs_equal_one_run(tmp_path, capsys):
    both = _run(tmp_path, "both", "dynamic", "--algos", "greedy_ne,idle")
    a = _run(tmp_path, "a", "dynamic", "--algos", "greedy_ne")
    b = _run(tmp_path, "b", "dynamic", "--algos", "idle")
    assert main(["bench", "merge", str(tmp_path / "a" / "dynamic.json"),
                 str(tmp_path / "b" / "dynamic.json"), "--out", str(tmp_path / "m")]) == 0
    merged = json.loads((tmp_path / "m" / "dynamic.json").read_text())
    assert dynamic.timeless(merged["episodes"]) == dynamic.timeless(both["episodes"])
    assert dynamic.timeless(merged["summary"]) == dynamic.timeless(both["summary"])
    assert [r["command"] for r in merged["runs"]] == [a["command"], b["command"]]
    assert "idle" in (tmp_path / "m" / "dynamic.md").read_text()


def test_merged_novel_cases_equal_one_run(tmp_path):
    both = _run(tmp_path, "both", "novel", "--algos", "idle", "--cases", "case1,case2")
    _run(tmp_path, "a", "novel", "--algos", "idle", "--cases", "case2")
    _run(tmp_path, "b", "novel", "--algos", "idle", "--cases", "case1")
    assert main(["bench", "merge", str(tmp_path / "a" / "novel.json"),
                 str(tmp_path / "b" / "novel.json"), "--out", str(tmp_path / "m")]) == 0
    merged = json.loads((tmp_path / "m" / "novel.json").read_text())
    assert dynamic.timeless(merged["episodes"]) == dynamic.timeless(both["episodes"])
    table = (tmp_path / "m" / "novel.md").read_text()
    assert table.index("case1") < table.index("case2")  # the paper's order, whatever the runs'


def test_a_method_in_two_runs_is_refused(tmp_path, capsys):
    _run(tmp_path, "a", "dynamic", "--algos", "idle")
    _run(tmp_path, "b", "dynamic", "--algos", "idle")
    assert main(["bench", "merge", str(tmp_path / "a" / "dynamic.json"),
                 str(tmp_path / "b" / "dynamic.json"), "--out", str(tmp_path / "m")]) == 2
    assert "idle is in two of the runs" in capsys.readouterr().err


def test_with_replace_the_later_run_gives_the_method_and_the_history_says_so(tmp_path):
    a = _run(tmp_path, "a", "novel", "--algos", "idle,greedy_ne", "--cases", "case1,case2")
    b = _run(tmp_path, "b", "novel", "--algos", "greedy_ne", "--cases", "case2")
    b["episodes"]["case2"]["greedy_ne"][0]["utility"] += 1.0  # tell the two runs apart
    (tmp_path / "b" / "novel.json").write_text(json.dumps(b))
    assert main(["bench", "merge", str(tmp_path / "a" / "novel.json"),
                 str(tmp_path / "b" / "novel.json"), "--replace",
                 "--out", str(tmp_path / "m")]) == 0
    merged = json.loads((tmp_path / "m" / "novel.json").read_text())
    assert merged["episodes"]["case2"]["greedy_ne"] == b["episodes"]["case2"]["greedy_ne"]
    assert merged["episodes"]["case1"] == a["episodes"]["case1"]
    assert merged["episodes"]["case2"]["idle"] == a["episodes"]["case2"]["idle"]
    assert [r.get("replaced") for r in merged["runs"]] == [["case2/greedy_ne"], None]


def test_unreadable_run_is_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    assert main(["bench", "merge", str(bad), "--out", str(tmp_path / "m")]) == 2
    err = capsys.readouterr().err
    assert "cannot read" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("other", [{"kind": "static"}])
def test_other_kinds_are_refused(other):
    from swarm.errors import SwarmError

    with pytest.raises(SwarmError):
        dynamic.merge_runs([{**other, "seeds": [0], "steps": 1}])


def test_merged_static_runs_equal_one_run_and_the_ratio_is_to_the_best_of_all(tmp_path):
    def static(name: str, algos: str) -> dict[str, Any]:
        out = tmp_path / name
        assert main(["bench", "static", "--quick", "--algos", algos, "--rounds", "4",
                     "--out", str(out)]) == 0
        return json.loads((out / "static.json").read_text())

    both = static("both", "greedy_ne,idle")
    static("a", "idle")
    static("b", "greedy_ne")
    assert main(["bench", "merge", str(tmp_path / "a" / "static.json"),
                 str(tmp_path / "b" / "static.json"), "--out", str(tmp_path / "m")]) == 0
    merged = json.loads((tmp_path / "m" / "static.json").read_text())
    assert dynamic.timeless(merged["summary"]) == dynamic.timeless(both["summary"])
    assert merged["summary"]["idle"]["relative"][0] == 0.0  # against GreedyNE, not itself
    assert "greedy_ne" in (tmp_path / "m" / "static.md").read_text()
    assert main(["bench", "merge", str(tmp_path / "a" / "static.json"),
                 str(tmp_path / "a" / "static.json"), "--out", str(tmp_path / "x")]) == 2
    # the same snapshot rule at other code (another problem): refused, not mixed
    other = json.loads((tmp_path / "b" / "static.json").read_text())
    assert all(p["digest"] for p in other["problems"])
    other["problems"][0]["digest"] = "0" * 12
    (tmp_path / "c.json").write_text(json.dumps(other))
    assert main(["bench", "merge", str(tmp_path / "a" / "static.json"), str(tmp_path / "c.json"),
                 "--out", str(tmp_path / "y")]) == 2
    # runs from two kinds of processor whose reference episodes agree: one table
    mine = json.loads((tmp_path / "a" / "static.json").read_text())
    assert all(f["triggers"] > 0 for f in mine["machine"]["reference"]["figures"].values())
    other = json.loads((tmp_path / "b" / "static.json").read_text())
    other["machine"]["cpu"] = "another processor"
    (tmp_path / "d.json").write_text(json.dumps(other))
    assert main(["bench", "merge", str(tmp_path / "a" / "static.json"), str(tmp_path / "d.json"),
                 "--out", str(tmp_path / "z")]) == 0
    assert dynamic.timeless(json.loads((tmp_path / "z" / "static.json").read_text())["summary"]) \
        == dynamic.timeless(both["summary"])
    # ... whose reference episodes differ (other numerics): refused
    other["machine"]["reference"]["digest"] = "0" * 16
    (tmp_path / "e.json").write_text(json.dumps(other))
    assert main(["bench", "merge", str(tmp_path / "a" / "static.json"), str(tmp_path / "e.json"),
                 "--out", str(tmp_path / "w")]) == 2
    # runs of two processors without a reference (recorded before it existed): refused
    for name, run in (("f.json", mine), ("g.json", other)):
        run = json.loads(json.dumps(run))
        run["machine"].pop("reference")
        (tmp_path / name).write_text(json.dumps(run))
    assert main(["bench", "merge", str(tmp_path / "f.json"), str(tmp_path / "g.json"),
                 "--out", str(tmp_path / "v")]) == 2
    # one run with a reference and one without, on one processor: other numerics, refused
    old = json.loads((tmp_path / "b" / "static.json").read_text())
    old["machine"].pop("reference")
    (tmp_path / "h.json").write_text(json.dumps(old))
    assert main(["bench", "merge", str(tmp_path / "a" / "static.json"), str(tmp_path / "h.json"),
                 "--out", str(tmp_path / "u")]) == 2


def test_a_novel_table_pairs_nac_with_each_method_by_seed_within_each_case(tmp_path):
    import numpy as np

    run = _run(tmp_path, "n", "novel", "--algos", "nac,idle", "--cases", "case1,case2")
    for case in ("case1", "case2"):
        eps = run["episodes"][case]
        want = np.mean([a["utility"] - b["utility"] for a, b in zip(eps["nac"], eps["idle"],
                                                                     strict=True)])
        mean, lo, hi = run["paired"][case]["idle"]["utility"]
        assert mean == pytest.approx(want) and lo <= mean <= hi
        assert "nac" not in run["paired"][case]  # not against itself
    table = (tmp_path / "n" / "novel.md").read_text()
    assert "nac minus each, paired by seed within each case" in table


def test_a_quick_run_carries_the_quick_reference_and_never_merges_with_a_full_one(tmp_path):
    quick = _run(tmp_path, "q", "dynamic", "--algos", "idle")
    assert quick["machine"]["reference"]["robots"] == 24  # the scene of QUICK_REFERENCE
    full = json.loads((Path(__file__).resolve().parents[3] / "docs" / "results"
                       / "dynamic.json").read_text())
    assert "robots" not in full["machine"]["reference"]
    with pytest.raises(SwarmError, match="reference episodes differ"):
        merge_owners([quick, full], lambda run: [], replace=True)


def test_the_round_budget_changes_the_episodes_and_runs_of_two_budgets_never_merge(tmp_path):
    few = _run(tmp_path, "r1", "dynamic", "--algos", "ks2", "--rounds", "1")
    many = _run(tmp_path, "r20", "dynamic", "--algos", "ks2")
    assert (few["rounds"], many["rounds"]) == (1, 20)
    # one round a trigger: a trigger's solve stops after its first round
    assert all(ep["rounds"] <= ep["triggers"] for ep in few["episodes"]["ks2"])
    assert dynamic.timeless(few["episodes"]) != dynamic.timeless(many["episodes"])
    with pytest.raises(SwarmError, match="rounds per trigger"):
        dynamic.merge_runs([few, many])


def test_the_round_budget_table_pairs_nac_with_each_method_per_budget(tmp_path, capsys):
    for r in ("1", "3"):
        _run(tmp_path, f"r{r}", "dynamic", "--algos", "nac,ks2", "--rounds", r)
    runs = [str(tmp_path / f"r{r}" / "dynamic.json") for r in ("3", "1")]
    assert main(["bench", "budget", *runs, "--out", str(tmp_path / "b")]) == 0
    data = json.loads((tmp_path / "b" / "budget.json").read_text())
    assert list(data["budgets"]) == ["1", "3"]  # ordered by budget
    for r in ("1", "3"):
        run = json.loads((tmp_path / f"r{r}" / "dynamic.json").read_text())
        eps = {a: {e["seed"]: e for e in es} for a, es in run["episodes"].items()}
        diff = [eps["nac"][s]["utility"] - eps["ks2"][s]["utility"] for s in (0, 1)]
        assert data["budgets"][r]["paired"]["ks2"]["utility"][0] == pytest.approx(sum(diff) / 2)
        assert set(data["budgets"][r]["means"]) == {"nac", "ks2"}
    assert (tmp_path / "b" / "budget.png").stat().st_size > 0
    assert "R = 1 rounds" in (tmp_path / "b" / "budget.md").read_text()
    capsys.readouterr()
    assert main(["bench", "budget", runs[0], runs[0], "--out", str(tmp_path / "c")]) != 0
    assert "two runs of one round budget" in capsys.readouterr().err


def test_static_pairs_nac_with_each_method_by_snapshot():
    from swarm.bench.static import _paired

    def snap(nac: float, ks2: float, idle: float) -> dict[str, Any]:
        return {"runs": {"nac": {"utility": nac}, "ks2": {"utility": ks2},
                         "idle": {"utility": idle}}}

    per = [snap(1.0, 0.8, 0.0), snap(0.5, 0.5, 0.0), snap(0.9, 1.0, 0.0)]
    best = np.array([1.0, 0.5, 1.0])  # the best method's utility on each snapshot
    paired = _paired(per, ["nac", "ks2", "idle"], best)
    assert set(paired) == {"ks2", "idle"}
    ks2 = paired["ks2"]
    assert ks2["wins"] == [1, 1, 1] and ks2["snapshots"] == 3
    assert ks2["utility"][0] == pytest.approx((0.2 + 0.0 - 0.1) / 3)
    lo, hi = ks2["utility"][1:]
    assert lo <= ks2["utility"][0] <= hi
    # over the best method of each snapshot: 1.0, 0.5, 1.0
    assert ks2["relative"][0] == pytest.approx((0.2 + 0.0 - 0.1) / 3)
    assert paired["idle"]["wins"] == [3, 0, 0]
    assert _paired(per, ["ks2", "idle"], best) == {}  # no NAC, nothing to pair
