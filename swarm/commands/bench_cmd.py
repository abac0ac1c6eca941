"""`swarm bench static|dynamic|novel|report`: the paper's experiments, in-process."""
from __future__ import annotations

import argparse
import json
import os
import shlex
from pathlib import Path
from typing import Any

from swarm.bench.harness import NON_LEARNED
from swarm.commands.common import nonneg, positive
from swarm.commands.sim_cmd import parse_seeds
from swarm.errors import SwarmError


def _algos(text: str) -> list[str]:
    from swarm.coalition.algorithms import ALGORITHMS

    names = [a.strip() for a in text.split(",") if a.strip()]
    bad = [a for a in names if a not in ALGORITHMS or a == "exact"]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"unknown algorithm(s) {', '.join(bad) or text!r}")
    return names


def register(sub: Any) -> dict[str, Any]:
    b = sub.add_parser("bench", help="the paper's experiments: static, dynamic, novel")
    kinds = b.add_subparsers(dest="bench", metavar="KIND", required=True)
    for kind in ("static", "dynamic", "novel"):
        p = kinds.add_parser(kind, help=f"the {kind} experiment")
        p.add_argument("--algos", type=_algos, default=list(NON_LEARNED))
        p.add_argument("--quick", action="store_true", help="reduced size (the test suite's)")
        p.add_argument("--out", default="results", help="output folder")
        if kind == "static":
            p.add_argument("--rounds", type=positive, default=20)
            p.add_argument("--per-round", "--budget", dest="budget", type=nonneg, default=0,
                           help="KS-COAL: received chains a robot extends per round, first "
                                "in first out (0 = all)")
            p.add_argument("--problem", default=None, help="a problem file instead of the snapshot")
            p.add_argument("--seed", type=nonneg, default=0)
            p.add_argument("--step", type=nonneg, default=50)
            p.add_argument("--start", choices=("idle", "previous"), default="idle",
                           help="start from all idle, or from the snapshot's previous solution")
        else:
            p.add_argument("--seeds", type=parse_seeds, default=None, help="default 0-9")
            p.add_argument("--steps", type=positive, default=None)
            p.add_argument("--jobs", type=positive, default=os.cpu_count() or 1)
    r = kinds.add_parser("report", help="write docs/results.md from the bench files")
    r.add_argument("--dir", default="results")
    r.add_argument("-o", "--output", default="docs/results.md")
    return {"bench": cmd_bench}


def cmd_bench(args: argparse.Namespace) -> int:
    from swarm.bench import dynamic, report, static

    if args.bench == "report":
        d = Path(args.dir)
        if not d.is_dir():
            raise SwarmError(f"no results folder {d} (run swarm bench static|dynamic|novel)")
        print(f"wrote {report.build_report(d, Path(args.output))}")
        return 0
    out = Path(args.out)
    command = "swarm " + " ".join(shlex.quote(a) for a in args.argv)
    if args.bench == "static":
        data = static.run_static(args.algos, args.rounds, args.budget, args.quick, args.problem,
                                 args.seed, args.step, out, args.start)
    else:
        seeds = args.seeds if args.seeds is not None else ([0, 1] if args.quick else
                                                            list(range(10)))
        steps = args.steps or (20 if args.quick else None)
        run = dynamic.run_dynamic if args.bench == "dynamic" else dynamic.run_novel
        data = run(args.algos, seeds, steps, args.jobs, args.quick, out)
    data["command"] = command
    js = out / f"{args.bench}.json"
    js.write_text(json.dumps(data, indent=1) + "\n")
    print((out / f"{args.bench}.md").read_text())
    print(f"wrote {js} and its .md/.png beside it")
    return 0
