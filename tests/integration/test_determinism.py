"""One answer on every processor (docs/determinism.md): `swarm sim`, `swarm snapshot` and
`swarm solve` give byte-identical figures natively and on the processors this machine can
emulate (numpy's dispatch level and OpenBLAS's core type, set in each child's environment,
never in the suite's), and a lockstep run with half its agents on an emulated processor is
`swarm sim`'s episode. `benchmarks/check_determinism.py` is the long form (3 seeds x 200
steps)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from swarm.bench.processors import EMULATED, episode_figures, without_clocks
from swarm.config import load_scenario
from swarm.episode import run_episode

ROOT = Path(__file__).resolve().parents[2]
SWARM = [sys.executable, "-m", "swarm.cli"]


def _changes_something(setting: str) -> bool:
    """False for a setting that only disables numpy features this processor lacks (on a
    processor without AVX-512, "avx2" is the native dispatch): running it would repeat the
    native run, so it is left out here and runs where it emulates something."""
    from numpy._core._multiarray_umath import __cpu_features__ as have

    env = EMULATED[setting]
    if set(env) != {"NPY_DISABLE_CPU_FEATURES"}:
        return bool(env)
    return any(have.get(f, False) for f in env["NPY_DISABLE_CPU_FEATURES"].split())


SETTINGS = ("native", *(s for s in ("sse4+sandybridge", "avx2", "prescott")
                        if _changes_something(s)))


def _swarm(setting: str, *args: str, timeout: float = 240.0) -> str:
    out = subprocess.run([*SWARM, *args], env={**os.environ, **EMULATED[setting]},
                         capture_output=True, text=True, timeout=timeout, check=False, cwd=ROOT)
    assert out.returncode == 0, f"swarm {' '.join(args)} under {setting}: {out.stderr[-800:]}"
    return out.stdout


def _each_setting(*args: str) -> dict[str, str]:
    with ThreadPoolExecutor(max_workers=2) as pool:
        outs = pool.map(lambda s: _swarm(s, *args), SETTINGS)
        return dict(zip(SETTINGS, outs))


@pytest.mark.timeout(600)
@pytest.mark.parametrize("algo", ["ks2", "nac", "greedy_ne"])
def test_swarm_sim_gives_one_episode_on_every_processor(algo):
    outs = _each_setting("sim", "--algo", algo, "--seeds", "1", "--steps", "25", "--json")
    figures = {s: without_clocks(json.loads(o)) for s, o in outs.items()}
    assert all(f == figures["native"] for f in figures.values()), figures
    episode = figures["native"]["episodes"][0]
    assert episode["triggers"] > 0 and episode["utility"] > 0  # something was decided


@pytest.mark.timeout(600)
def test_swarm_snapshot_and_solve_give_one_answer_on_every_processor(tmp_path):
    files = {}
    for s in ("native", "sse4+sandybridge"):
        files[s] = tmp_path / f"{s}.json"
        _swarm(s, "snapshot", "--seed", "2", "--step", "20", "-o", str(files[s]))
    assert files["native"].read_bytes() == files["sse4+sandybridge"].read_bytes()
    for algo in ("ks2", "nac", "rl"):
        outs = _each_setting("solve", str(files["native"]), "--algo", algo, "--rounds", "10",
                             "--json")
        answers = {s: without_clocks(json.loads(o)) for s, o in outs.items()}
        assert all(a == answers["native"] for a in answers.values()), (algo, answers)


@pytest.mark.timeout(600)
def test_a_lockstep_run_with_half_its_agents_on_another_processor_is_swarm_sims(tmp_path):
    robots, steps, seed = 40, 60, 0
    out = subprocess.run(
        [sys.executable, str(ROOT / "examples/by_hand.py"), "-n", str(robots), "-t", str(steps),
         "-s", str(seed), "--mixed", "sse4+sandybridge", "--deadline", "60", "--log-dir", str(tmp_path),
         "--timeout", "400"],
        capture_output=True, text=True, timeout=500, check=False, cwd=ROOT)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    got = json.loads((tmp_path / "summary.json").read_text())
    odd = [p for p in tmp_path.glob("agent-*.log") if int(p.stem.split("-")[1]) % 2 == 1]
    assert len(odd) == 14  # 40 robots: 23 SWAT + 5 SCOUT agents, the odd ids emulated
    cfg = load_scenario("default").scaled(robots)
    want = episode_figures(run_episode(cfg, "ks2", seed, steps=steps).as_dict())
    assert {k: got["episode"][k] for k in want} == want
    # and `swarm sim` on the emulated processor gives the same episode
    emulated = json.loads(_swarm("sse4+sandybridge", "sim", "--algo", "ks2", "--robots", str(robots), "--seeds",
                                 str(seed), "--steps", str(steps), "--json"))["episodes"][0]
    assert episode_figures(emulated) == want
