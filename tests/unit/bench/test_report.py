"""`swarm bench report` renders a determinism run (benchmarks/check_determinism.py) as one row
per (algorithm, seed), saying how many settings gave the native run's figures."""
from __future__ import annotations

import json

from swarm.bench.processors import reference_episode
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


def test_a_run_whose_reference_differs_from_the_codes_is_marked_stale_for_that_method(tmp_path):
    table = "| a | b |\n|---|---|\n| 1 | 2 |"
    now = reference_episode(quick=True)
    other_nac = {**now, "digests": {**now["digests"], "nac": "0" * 16}}
    for name, machine in (("kpays", {"cpu": "old"}),
                          ("static", {"cpu": "new", "reference": now}),
                          ("dynamic", {"cpu": "new", "reference": other_nac}),
                          ("novel", {"cpu": "older", "reference": {"digest": "abc"}})):
        (tmp_path / f"{name}.json").write_text(json.dumps({"machine": machine,
                                                           "command": name}))
        (tmp_path / f"{name}.md").write_text(table)
    text = build_report(tmp_path, tmp_path / "results.md").read_text()
    sections = {part.split("\n")[0]: part for part in text.split("## ")[1:]}
    static, dynamic, novel, kpays = (next(v for k, v in sections.items() if k.startswith(t))
                                     for t in ("Convergence", "Long-term", "Novel", "Where k pays"))
    assert "Stale" not in static
    assert "**Stale for nac:**" in dynamic and "ks2" not in dynamic.split("Run it again")[0]
    assert "**Stale:**" in novel and "**Stale:**" in kpays  # one episode, or none: older code


def test_a_scaling_run_is_one_row_per_density_and_size_with_its_fits(tmp_path):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "benchmarks"))
    from bench_scaling import fit

    point = {"steps_per_s": 2.0, "wall_per_step_s": 0.5, "agent_cpu_per_step_s": 0.8,
             "deliveries_per_step": 1234.4, "peak_pss_bytes": 2 * 1024 ** 3, "equals_sim": True}
    points = [{**point, "density": d, "robots": n} for d in ("fixed", "constant")
              for n in (40, 80)]
    a, b = fit([40, 80, 160], [1.0, 4.0, 16.0])  # wall = N^2 / 1600
    assert abs(b - 2.0) < 1e-12 and abs(a - 1 / 1600) < 1e-15
    (tmp_path / "scaling.json").write_text(json.dumps({
        "machine": {"cpu": "x", "reference": {"digest": "d"}}, "command": "bench_scaling",
        "points": points, "fits": {"fixed": {"exponent": 2.0, "cpu_exponent": 1.9},
                                   "constant": {"exponent": 1.25, "cpu_exponent": 1.1}}}))
    text = build_report(tmp_path, tmp_path / "results.md").read_text()
    assert "## The cost of a swarm up step against the team's size" in text
    assert "| constant | 80 | 2.00 | 0.50 | 0.80 | 1234 | 2.00 | yes |" in text
    assert "fixed: wall per step ~ N^2.00, agent CPU per step ~ N^1.90" in text
    assert "constant: wall per step ~ N^1.25" in text


def test_a_browser_lag_run_is_one_row_with_the_most_and_the_mean_behind(tmp_path):
    (tmp_path / "viewer_lag_browser.json").write_text(json.dumps({
        "machine": {"cpu": "x", "reference": {"digest": "d"}}, "command": "lag",
        "robots": 170, "steps": 60, "clock": "lockstep", "grabs": 44, "read": 42,
        "behind_max": 4, "behind_mean": 0.619, "samples": [], "notes": "how it was read"}))
    text = build_report(tmp_path, tmp_path / "results.md").read_text()
    assert "## The live viewer's lag at 170 robots in Chromium (software GL)" in text
    assert "| 170 | 60 | lockstep | 44 | 42 | 4 | 0.62 |" in text
    assert "how it was read" in text
