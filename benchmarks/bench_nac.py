"""What one agent pays for NAC at a trigger, on the default scene's 120-robot problem.

    .venv/bin/python benchmarks/bench_nac.py [--model FILE] [--repeats 200] [--out results/bench_nac.json]

Per snapshot (seed, step) of the default scene (`swarm.episode.snapshot_problem`):
- `graph`: the team graph with its features (`swarm.nac.graph.team_graph`);
- `init`: HGAN-Init's forward pass alone (`NacModel.init_outputs`), what NAC runs;
- `forward`: both branches (`NacModel.forward`), what NACK runs;
- `plan`: graph, HGAN-Init and the choice of nu_0 together, as `swarm.nac.infer.plan` runs
  them: what one NAC agent pays at a trigger.
`graph` and `plan` run each repeat on a fresh copy of the problem (copied outside the
timing), so the utilities' own caches (the capture kinds' per-robot exit distances) are
cold, as in an agent, which builds its problem anew at every trigger; its KS-COAL solve
reuses them afterwards.
Times are wall-clock (`time.perf_counter`); the JSON has seconds, the table milliseconds.
A benchmark prints figures; it asserts nothing about time.
"""
from __future__ import annotations

import os

# one BLAS thread, as in every agent process (swarm up sets it; docs/runtime.md): a pool
# of BLAS threads would spin against whatever else runs on the cores
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse
import copy
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from swarm.bench.harness import machine
from swarm.config import load_scenario
from swarm.episode import snapshot_problem
from swarm.model.team import TeamUtility
from swarm.nac.graph import team_graph
from swarm.nac.infer import load_model, plan, segments

SNAPSHOTS = ((1, 30), (3, 90), (5, 150))
RESULTS = Path(__file__).resolve().parents[1] / "results"


def timed(fn: Any, repeats: int, setup: Any = lambda: None) -> dict[str, float]:
    """Median, p90 and min seconds of `fn(setup())`, `setup` untimed."""
    fn(setup())  # warm-up
    samples = []
    for _ in range(repeats):
        arg = setup()
        t0 = time.perf_counter()
        fn(arg)
        samples.append(time.perf_counter() - t0)
    a = np.asarray(samples)
    return {"median_s": float(np.median(a)), "p90_s": float(np.percentile(a, 90)),
            "min_s": float(a.min())}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default=None, help="default: the shipped model")
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--out", default=str(RESULTS / "bench_nac.json"))
    args = ap.parse_args(argv)
    model = load_model(args.model)
    cfg = load_scenario("default")
    rows: list[dict[str, Any]] = []
    for seed, step in SNAPSHOTS:
        problem = snapshot_problem(cfg, seed, step)
        pristine = copy.deepcopy(problem)  # before any evaluation: cold utility caches
        g = team_graph(problem)
        rows.append({
            "seed": seed, "step": step, "robots": g.n_robots, "tasks": g.n_tasks,
            "edges": g.n_edges,
            "graph": timed(team_graph, args.repeats, lambda q=pristine: copy.deepcopy(q)),
            "init": timed(lambda _, g=g: model.init_outputs(g, segments(g)), args.repeats),
            "forward": timed(lambda _, g=g: model.forward(g), args.repeats),
            "plan": timed(lambda p: plan(p, model, TeamUtility(p)), args.repeats,
                          lambda q=pristine: copy.deepcopy(q)),
        })
    print(f"{'snapshot':>10} {'robots':>6} {'tasks':>5} {'edges':>5} "
          f"{'graph ms':>11} {'init ms':>11} {'forward ms':>11} {'plan ms':>11}  (median/p90)")
    for r in rows:
        def ms(k: str, r: dict[str, Any] = r) -> str:
            return f"{1e3 * r[k]['median_s']:.2f}/{1e3 * r[k]['p90_s']:.2f}"
        print(f"{r['seed']:>4}:{r['step']:<5} {r['robots']:>6} {r['tasks']:>5} {r['edges']:>5} "
              f"{ms('graph'):>11} {ms('init'):>11} {ms('forward'):>11} {ms('plan'):>11}")
    out = {"machine": machine(),
           "model": str(args.model or "shipped"), "architecture": model.architecture,
           "repeats": args.repeats, "snapshots": rows}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
