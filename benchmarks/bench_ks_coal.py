"""KS-COAL for k = 1..4 on a snapshot of the default scenario, with GreedyNE for reference.

    .venv/bin/python benchmarks/bench_ks_coal.py [--ks 1,2,3,4] [--timeout 120]
        [--problem FILE | --scenario default --seed 0 --step 50] [--out FILE]
        [--repeat N] [--gc settled|default]

Each run is `solve(problem, algo, k=k, rounds=--rounds)` in its own worker process on the
same problem file, so that a k which does not finish within --timeout seconds (counted
from the worker's start, imports and file loading included) is killed and reported as
timed out rather than holding up the rest. `wall_s` is the solver's own wall time, to
convergence or to the rounds cap; with --repeat N each run is done N times (each in a
fresh worker) and `wall_s` is their median, `wall_s_runs` all of them: on a shared VM one
run's time can be a quarter off. The worker settles the cycle collector once the problem
is loaded, as every robot process does (`swarm.launch.settle_gc`); --gc default leaves
Python's. A benchmark prints figures; it asserts nothing.
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from bench_world import RESULTS, machine_info, write_json

from swarm.coalition.algorithms import solve
from swarm.config import load_scenario
from swarm.episode import snapshot_problem
from swarm.errors import SwarmError
from swarm.launch import settle_gc
from swarm.model.problem import IDLE, CoalitionProblem, load_problem, save_problem
from swarm.model.team import TeamUtility


def parse_ks(text: str) -> list[int]:
    """'1,2,3,4' -> [1, 2, 3, 4]; every k >= 1."""
    try:
        ks = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected k values like 1,2,3,4; got {text!r}") \
            from None
    if not ks or any(k < 1 for k in ks):
        raise argparse.ArgumentTypeError(f"every k must be >= 1, got {text!r}")
    return ks


def worker(problem_file: str, algo: str, k: int, rounds: int, gc_mode: str) -> int:
    """One solve; prints its figures as one JSON line."""
    problem = load_problem(problem_file)
    if gc_mode == "settled":
        settle_gc()
    res = solve(problem, algo, k=k or None, rounds=rounds)
    print(json.dumps({"algo": algo, "k": k or None, "rounds": res.rounds,
                      "converged": bool(res.converged), "consensus": bool(res.consensus),
                      "wall_s": res.wall_s, "utility": res.utility, "messages": res.messages,
                      "packets": res.packets, "gc": gc_mode, "status": "ok"}))
    return 0


def run_one(problem_file: str, algo: str, k: int, rounds: int, timeout: float,
            gc_mode: str) -> dict[str, Any]:
    """Run one worker process under a wall-clock limit of `timeout` seconds."""
    cmd = [sys.executable, __file__, "--worker", algo, str(k), "--problem", problem_file,
           "--rounds", str(rounds), "--gc", gc_mode]
    row: dict[str, Any] = {"algo": algo, "k": k or None}
    t0 = time.perf_counter()
    try:
        out = subprocess.run(cmd, check=False, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        row.update({"status": f"timed out after {timeout:g} s", "process_s": timeout})
        return row
    row["process_s"] = time.perf_counter() - t0
    if out.returncode != 0:
        last = (out.stderr.strip().splitlines() or ["no output"])[-1]
        row["status"] = f"failed (exit {out.returncode}): {last}"
        return row
    row.update(json.loads(out.stdout.strip().splitlines()[-1]))
    return row


def run_repeated(problem_file: str, algo: str, k: int, args: argparse.Namespace) -> dict[str, Any]:
    """`run_one` --repeat times: the first run's row with `wall_s` the median of the runs
    and `wall_s_runs` each; the first failure's row if any run failed (the runs are
    deterministic: one that fails or times out would again)."""
    rows = [run_one(problem_file, algo, k, args.rounds, args.timeout, args.gc)
            for _ in range(args.repeat)]
    bad = [r for r in rows if r["status"] != "ok"]
    if bad:
        return bad[0]
    row = dict(rows[0])
    walls = [r["wall_s"] for r in rows]
    row.update(wall_s=statistics.median(walls), wall_s_runs=walls,
               process_s=sum(r["process_s"] for r in rows))
    return row


def describe(problem: CoalitionProblem) -> dict[str, Any]:
    kinds: dict[str, int] = {}
    for t in problem.tasks:
        kinds[t.kind] = kinds.get(t.kind, 0) + 1
    return {"robots": problem.n_robots, "tasks": problem.n_tasks, "kinds": kinds,
            "edges": None if problem.complete else len(problem.edges()),
            "components": len(np.unique(problem.components)),
            "initial_assigned": int(np.count_nonzero(problem.initial != IDLE)),
            "initial_utility": TeamUtility(problem).rho(problem.initial),
            "meta": problem.meta}


def print_table(rows: list[dict[str, Any]]) -> None:
    print(f"  {'algo':<10} {'k':>2} {'rounds':>6} {'converged':>9} {'wall_s':>9} "
          f"{'utility':>9} {'messages':>10} {'packets':>9}")
    for r in rows:
        k = "-" if r["k"] is None else str(r["k"])
        if r["status"] != "ok":
            print(f"  {r['algo']:<10} {k:>2}  {r['status']}")
            continue
        print(f"  {r['algo']:<10} {k:>2} {r['rounds']:>6} {r['converged']!s:>9} "
              f"{r['wall_s']:>9.3f} {r['utility']:>9.5f} {r['messages']:>10} {r['packets']:>9}"
              + (f"   runs {min(r['wall_s_runs']):.3f}-{max(r['wall_s_runs']):.3f} s"
                 if len(r.get("wall_s_runs", ())) > 1 else ""))


def load_or_build(args: argparse.Namespace) -> tuple[CoalitionProblem, str]:
    if args.problem:
        return load_problem(args.problem), f"file {args.problem}"
    cfg = load_scenario(args.scenario)
    if not 0 <= args.step < cfg.world.steps:
        raise SwarmError(f"--step {args.step} is outside the episode (0..{cfg.world.steps - 1})")
    problem = snapshot_problem(cfg, args.seed, args.step)
    problem.meta.update({"scenario": cfg.name, "seed": args.seed})
    return problem, (f"{cfg.name} scenario, seed {args.seed}, step {args.step} "
                     f"(coordinated by greedy_ne up to it)")


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--problem", default=None, help="a coalition-problem file instead")
    p.add_argument("--scenario", default="default")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--step", type=int, default=50)
    p.add_argument("--ks", type=parse_ks, default=[1, 2, 3, 4], help="e.g. 1,2,3,4")
    p.add_argument("--rounds", type=int, default=500, help="rounds cap of each run")
    p.add_argument("--timeout", type=float, default=120.0, help="seconds per run")
    p.add_argument("--out", type=Path, default=RESULTS / "bench_ks_coal.json")
    p.add_argument("--repeat", type=int, default=1,
                   help="runs of each (fresh workers); wall_s is their median")
    p.add_argument("--gc", choices=("settled", "default"), default="settled",
                   help="the workers' cycle collector: as a robot process has it, or Python's")
    p.add_argument("--worker", nargs=2, metavar=("ALGO", "K"), help=argparse.SUPPRESS)
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.worker:
        return worker(args.problem, args.worker[0], int(args.worker[1]), args.rounds, args.gc)
    if args.repeat < 1:
        print("bench_ks_coal: error: --repeat must be >= 1", file=sys.stderr)
        return 2
    try:
        problem, source = load_or_build(args)
    except SwarmError as e:
        print(f"bench_ks_coal: error: {e}", file=sys.stderr)
        return 2
    info = describe(problem)
    machine = machine_info()
    print(f"problem: {source}: {info['robots']} robots, {info['tasks']} tasks {info['kinds']}, "
          f"{info['edges']} edges, {info['components']} components, initial rho "
          f"{info['initial_utility']:.5f}")
    print(f"machine: {machine['platform']}, {machine['cpus']} CPUs, python "
          f"{machine['python']}, numpy {machine['numpy']}, load {machine.get('loadavg')}")
    print(f"rounds cap {args.rounds}, timeout {args.timeout:g} s per run, {args.repeat} run(s) "
          f"each, collector {args.gc}")
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        path = str(Path(tmp) / "problem.json")
        save_problem(problem, path)
        for algo, k in [("greedy_ne", 0)] + [("ks", k) for k in args.ks]:
            rows.append(run_repeated(path, algo, k, args))
            print(f"  ... {algo} k={k or '-'}: {rows[-1]['status']} "
                  f"({rows[-1]['process_s']:.1f} s in the worker)", file=sys.stderr, flush=True)
    print_table(rows)
    write_json({"bench": "ks_coal", "source": source, "problem": info, "rounds_cap": args.rounds,
                "timeout_s": args.timeout, "repeat": args.repeat, "gc": args.gc,
                "machine": machine, "runs": rows}, args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
