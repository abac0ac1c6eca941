"""`swarm bench report` renders a determinism run (benchmarks/check_determinism.py) as one row
per (algorithm, seed), saying how many settings gave the native run's figures."""
from __future__ import annotations

import json

from swarm.bench.report import build_report


def _run(algo: str, seed: int, setting: str, utility: float) -> dict:
    return {"algo": algo, "seed": seed, "setting": setting, "wall_s": 1.0,
            "figures": {"captures": 3, "utility": utility, "triggers": 5}}


def test_a_determinism_run_is_one_row_per_algorithm_and_seed(tmp_path):
    settings = {"native": {}, "prescott": {"OPENBLAS_CORETYPE": "Prescott"}}
    runs = [_run("ks2", 0, "native", 1.5), _run("ks2", 0, "prescott", 1.5),
            _run("nac", 0, "native", 2.0), _run("nac", 0, "prescott", 2.0000000000000004)]
    (tmp_path / "determinism.json").write_text(json.dumps(
        {"kind": "determinism", "machine": {"cpu": "x"}, "command": "check", "steps": 200,
         "settings": settings, "identical": False, "runs": runs}))
    text = build_report(tmp_path, tmp_path / "results.md").read_text()
    assert "| ks2 | 0 | 3 | 1.5 | 5 | 2/2 |" in text
    assert "| nac | 0 | 3 | 2.0 | 5 | 1/2 |" in text
    assert "prescott (OPENBLAS_CORETYPE=Prescott)" in text and "Identical everywhere: NO" in text


def test_a_run_without_a_reference_episode_is_marked_stale(tmp_path):
    table = "| a | b |\n|---|---|\n| 1 | 2 |"
    for name, machine in (("kpays", {"cpu": "old"}),
                          ("static", {"cpu": "new", "reference": {"digest": "abc"}})):
        (tmp_path / f"{name}.json").write_text(json.dumps({"machine": machine,
                                                           "command": name}))
        (tmp_path / f"{name}.md").write_text(table)
    text = build_report(tmp_path, tmp_path / "results.md").read_text()
    static, kpays = text.split("## ")[1:]
    assert static.startswith("Convergence") and "Stale" not in static
    assert kpays.startswith("Where k pays") and "**Stale:**" in kpays
