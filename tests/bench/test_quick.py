"""The `--quick` experiments end to end: outputs exist and say what the paper compares."""
from __future__ import annotations

import json

import pytest

from swarm.cli import main


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    return tmp_path_factory.mktemp("bench")


def test_static_quick(out, capsys):
    assert main(["bench", "static", "--quick", "--out", str(out)]) == 0
    data = json.loads((out / "static.json").read_text())
    algos = {"ks2", "ks3", "ks4", "random_k", "greedy_ne", "fast_max_sum", "idle"}
    assert len(data["problems"]) == 2  # --quick: the first two snapshots
    assert set(data["summary"]) == algos
    assert (out / "static.png").stat().st_size > 1000
    assert "| ks2 |" in (out / "static.md").read_text()
    for p in data["problems"]:
        runs = p["runs"]
        assert set(runs) == algos
        # longer chains never end below shorter ones when all converge, and cost more
        if runs["ks2"]["converged"] and runs["ks3"]["converged"]:
            assert runs["ks3"]["utility"] >= runs["ks2"]["utility"] - 1e-9
        assert runs["ks3"]["messages"] >= runs["ks2"]["messages"]
        assert runs["idle"]["utility"] == 0.0 and runs["idle"]["messages"] == 0  # the floor
        for algo, r in runs.items():
            if algo != "idle":
                assert r["history"] and r["history"][-1]["round"] == r["rounds"]
    for v in data["summary"].values():  # mean and std over the problems
        assert v["converged"] <= 2 and v["relative"][0] <= 1.0 + 1e-12
    assert data["command"].startswith("swarm bench static")


def test_dynamic_quick(out):
    assert main(["bench", "dynamic", "--quick", "--jobs", "1", "--algos", "ks2,greedy_ne",
                 "--out", str(out)]) == 0
    data = json.loads((out / "dynamic.json").read_text())
    assert set(data["summary"]) == {"ks2", "greedy_ne"}
    eps = data["episodes"]["ks2"]
    assert len(eps) == 2 and all(e["score"] == e["captures"] - e["taken"] for e in eps)
    assert (out / "dynamic.png").exists()


def test_novel_quick_and_report(out, tmp_path):
    assert main(["bench", "novel", "--quick", "--jobs", "1", "--algos", "ks2,fast_max_sum",
                 "--seeds", "0", "--steps", "10", "--out", str(out)]) == 0
    data = json.loads((out / "novel.json").read_text())
    assert set(data["cases"]) == {"case1", "case2", "case3", "case4"}
    report = tmp_path / "results.md"
    assert main(["bench", "report", "--dir", str(out), "-o", str(report)]) == 0
    text = report.read_text()
    assert "Novel scenarios" in text and "Command: `swarm bench novel" in text
    assert "Machine:" in text
