"""`swarm up` at 170 robots, several methods x seeds, each against `swarm sim` on its seed.

    python benchmarks/bench_up_series.py [--algos ks2,nac,greedy_ne] [--seeds 0-4] \
        [--steps 60] [--clock realtime] [--runs DIR] [-o results/up_series.json]

A method is an algorithm, or ALGO:BETWEEN for one whose robots execute BETWEEN while a
trigger's rounds run (`swarm up --between`: anytime, the default, or hold), e.g.
`--algos ks2,ks2:hold`.

Runs `benchmarks/bench_up.py` once per (method, seed), one after the other, methods
interleaved within each seed (so a drift of the machine's speed falls on every method
alike), each run's file kept in `--runs` (a run already there is read, not run again: an
interrupted series goes on). Then per method:

- utility and captures of the run over those of `swarm sim`'s episode of the same seed and
  steps (the lockstep episode, which `swarm up --clock lockstep` equals), as the ratio of
  the sums over seeds, with a 95% bootstrap interval over seeds;
- simulated steps per wall second (mean, lowest);
- late answers (deadlines the world server saw missed), in all and per team, and as a share
  of robot-steps (robots x steps);
- the defender agents' CPU seconds per defender-step (all threads, and the main thread).

And per pair of methods (the first against each other one, paired by seed): the difference
of the utility ratios and of the captures ratios, with bootstrap intervals. A benchmark
prints figures and writes them; it asserts nothing.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

from swarm.bench.harness import bootstrap, machine, write_outputs
from swarm.commands.sim_cmd import parse_seeds
from swarm.config import BETWEEN

HERE = Path(__file__).resolve().parent


def _ratio(runs: list[dict[str, Any]], key: str, want: str) -> list[float]:
    """sum(run key) / sum(sim want) over the seeds, with a bootstrap interval over seeds."""
    x = np.array([[r[key], r[want]] for r in runs], dtype=float)
    return bootstrap(x, stat=lambda a, axis=0: a[..., 0].sum(axis) / a[..., 1].sum(axis))


def _share(run: dict[str, Any], what: str) -> float:
    """One run's utility (captures) over `swarm sim`'s; nan where sim's is 0."""
    want = float(run[f"lockstep_{what}"])
    return float(run[what]) / want if want else float("nan")


def summarise(by_algo: dict[str, list[dict[str, Any]]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for algo, runs in by_algo.items():
        robot_steps = sum(r["robots"] * r["steps"] for r in runs)
        defender_steps = sum(r["agents"] * r["steps"] for r in runs)
        late = {t: sum(r["late_by_team"][t] for r in runs) for t in ("swat", "scout", "target")}
        sps = [r["steps_per_s"] for r in runs]
        out[algo] = {
            "seeds": [r["seed"] for r in runs],
            "utility_vs_sim": _ratio(runs, "utility", "lockstep_utility"),
            "captures_vs_sim": _ratio(runs, "captures", "lockstep_captures"),
            "steps_per_s_mean": float(np.mean(sps)), "steps_per_s_min": float(np.min(sps)),
            "late_answers": sum(late.values()), "late_by_team": late,
            "late_share": sum(late.values()) / max(robot_steps, 1),
            "agent_cpu_ms_per_defender_step": 1e3 * sum(r["agent_cpu_s"] for r in runs)
            / max(defender_steps, 1),
            "agent_main_cpu_ms_per_defender_step": 1e3 * sum(
                r["agent_cpu_by_phase_s"]["main"] for r in runs) / max(defender_steps, 1),
            "rounds_per_trigger": sum(r["agent_rounds"] for r in runs)
            / max(sum(r["agent_triggers"] for r in runs), 1),
        }
    algos = list(by_algo)
    paired: dict[str, Any] = {}
    for other in algos[1:]:
        a = {r["seed"]: r for r in by_algo[algos[0]]}
        b = {r["seed"]: r for r in by_algo[other]}
        seeds = sorted(set(a) & set(b))
        if not seeds:
            continue
        paired[f"{algos[0]}_minus_{other}"] = {
            "seeds": seeds,
            **{f"{what}_vs_sim": bootstrap(np.array(
                [_share(a[s], what) - _share(b[s], what) for s in seeds]))
                for what in ("utility", "captures")}}
    return {"methods": out, "paired": paired}


def table(summary: dict[str, Any]) -> str:
    def ci(v: list[float], pct: bool = True) -> str:
        f = (lambda x: f"{100 * x:.0f}%") if pct else (lambda x: f"{x:+.2f}")
        return f"{f(v[0])} [{f(v[1])}, {f(v[2])}]"

    rows = [("| method | utility vs sim | captures vs sim | steps/s (lowest) | late (SWAT / "
             "SCOUT / TARGET) | late share | agent CPU ms per defender-step (main) | "
             "rounds a trigger |"), "|---|---|---|---|---|---|---|---|"]
    for algo, m in summary["methods"].items():
        lt = m["late_by_team"]
        rows.append(f"| {algo} | {ci(m['utility_vs_sim'])} | {ci(m['captures_vs_sim'])} | "
                    f"{m['steps_per_s_mean']:.2f} ({m['steps_per_s_min']:.2f}) | "
                    f"{m['late_answers']} ({lt['swat']} / {lt['scout']} / {lt['target']}) | "
                    f"{100 * m['late_share']:.2f}% | "
                    f"{m['agent_cpu_ms_per_defender_step']:.1f} "
                    f"({m['agent_main_cpu_ms_per_defender_step']:.1f}) | "
                    f"{m['rounds_per_trigger']:.1f} |")
    for name, p in summary["paired"].items():
        rows.append(f"\n{name.replace('_minus_', ' minus ')}, paired by seed: utility ratio "
                    f"{ci(p['utility_vs_sim'], False)}, captures ratio "
                    f"{ci(p['captures_vs_sim'], False)}")
    return "\n".join(rows)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--algos", default="ks2,nac,greedy_ne")
    ap.add_argument("--seeds", type=parse_seeds, default=list(range(5)))
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--robots", type=int, default=170)
    ap.add_argument("--clock", choices=("lockstep", "realtime"), default="realtime")
    ap.add_argument("--runs", default="results/bench_up_series",
                    help="where each run's bench_up.json goes (and is found again)")
    ap.add_argument("-o", "--output", default="results/up_series.json")
    args = ap.parse_args()
    if args.clock != "realtime":
        raise SystemExit("bench_up_series: only --clock realtime compares with swarm sim")
    algos = [a for a in args.algos.split(",") if a]
    for a in algos:
        if a.partition(":")[2] not in ("", *BETWEEN):
            raise SystemExit(f"bench_up_series: {a}: after the colon one of {', '.join(BETWEEN)}")
    runs_dir = Path(args.runs)
    runs_dir.mkdir(parents=True, exist_ok=True)
    by_algo: dict[str, list[dict[str, Any]]] = {a: [] for a in algos}
    for seed in args.seeds:
        for algo in algos:
            name, _, between = algo.partition(":")
            path = runs_dir / f"{algo.replace(':', '-')}-seed{seed}.json"
            if not path.is_file():
                cmd = [sys.executable, str(HERE / "bench_up.py"), "--robots", str(args.robots),
                       "--steps", str(args.steps), "--seed", str(seed), "--algo", name,
                       "--clock", args.clock, "-o", str(path),
                       *(("--between", between) if between else ())]
                print(f"{algo} seed {seed}: {' '.join(cmd[1:])}", file=sys.stderr, flush=True)
                if subprocess.run(cmd, check=False).returncode != 0:
                    print(f"{algo} seed {seed} failed; going on", file=sys.stderr, flush=True)
                    continue
            by_algo[algo].append(json.loads(path.read_text()))
    summary = summarise({a: r for a, r in by_algo.items() if r})
    doc = {"machine": machine(), "command": "python benchmarks/bench_up_series.py "
           + " ".join(sys.argv[1:]), "robots": args.robots, "steps": args.steps,
           "clock": args.clock, "algos": algos, "seeds": args.seeds, "summary": summary,
           "runs": {a: [{k: r[k] for k in ("seed", "steps_per_s", "utility", "captures",
                                           "lockstep_utility", "lockstep_captures",
                                           "late_by_team", "agent_cpu_s")} for r in rs]
                    for a, rs in by_algo.items()},
           "notes": ("Each (method, seed) is one `benchmarks/bench_up.py --clock realtime` run "
                     "of `swarm up` (defenders' agents niced, the default), methods interleaved "
                     "within a seed. Ratios: the sum over seeds of the run's utility (captures) "
                     "over the sum of `swarm sim`'s on the same seeds and steps, [ratio, 2.5%, "
                     "97.5%] bootstrap over seeds. Late share: late answers over robots x steps. "
                     "Agent CPU: the defender agents' CPU seconds (all threads; main thread in "
                     "brackets) over defenders x steps.")}
    out = Path(args.output)
    md = table(summary)
    js, md_path = write_outputs(out.stem, doc, md, out.parent)
    print(md)
    print(f"wrote {js} and {md_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
