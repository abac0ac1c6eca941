"""`swarm bench static|dynamic|novel|report`: the paper's experiments, in-process (dynamic and
novel also on a Dask cluster: `--scheduler`, docs/sweeps.md)."""
from __future__ import annotations

import argparse
import json
import os
import shlex
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from swarm.coalition.algorithms import names
from swarm.commands import add_parser
from swarm.commands.common import MODEL_HELP, nonneg, positive
from swarm.commands.sim_cmd import parse_seeds
from swarm.errors import SwarmError

SCHEDULER_HELP = (
    "run the (case, algo, seed) episodes on a Dask distributed cluster instead of local "
    "processes (results equal the local run's but for wall-clock fields). On every lab "
    "machine: pip install -e \".[cluster]\"; on one: dask scheduler; on each: dask worker "
    "tcp://HOST:8786 --nworkers 2 --nthreads 1. See docs/sweeps.md")


def _listed(text: str, known: Sequence[str], what: str, show: bool = True) -> list[str]:
    """An argparse type's body: the comma-separated names of `text`, each one of `known`,
    else a one-line error naming the unknown ones (and, with `show`, the known ones)."""
    got = [m.strip() for m in text.split(",") if m.strip()]
    bad = [m for m in got if m not in known]
    if bad or not got:
        raise argparse.ArgumentTypeError(f"unknown {what} {', '.join(bad) or text!r}"
                                         + (f" (known: {', '.join(known)})" if show else ""))
    return got


def _methods(text: str) -> list[str]:
    from swarm.bench.accel import METHODS

    return _listed(text, METHODS, "method(s)")


def _algos(text: str) -> list[str]:

    return _listed(text, [a for a in names() if a != "exact"], "algorithm(s)", show=False)


def _cases(text: str) -> list[str]:
    from swarm.bench.dynamic import NOVEL_CASES

    return _listed(text, NOVEL_CASES, "case(s)")


def _ints(text: str) -> list[int]:
    try:
        values = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        values = []
    if not values or min(values) < 0:
        raise argparse.ArgumentTypeError(f"expected comma-separated steps, got {text!r}")
    return values


def _snapshots(text: str) -> list[tuple[int, int]]:
    try:
        pairs = [tuple(int(x) for x in item.split(":")) for item in text.split(",") if item]
    except ValueError:
        pairs = []
    if not pairs or any(len(p) != 2 or min(p) < 0 for p in pairs):
        raise argparse.ArgumentTypeError(f"expected SEED:STEP,..., got {text!r}")
    return [(p[0], p[1]) for p in pairs]


def _read_runs(paths: Sequence[str]) -> list[dict[str, Any]]:
    """The bench runs' JSON files, a one-line error for one that cannot be read."""
    runs = []
    for path in paths:
        try:
            runs.append(json.loads(Path(path).read_text()))
        except (OSError, ValueError) as e:
            raise SwarmError(f"cannot read {path}: {e}") from None
    return runs


def register(sub: Any) -> dict[str, Any]:
    b = add_parser(sub, "bench")
    kinds = b.add_subparsers(dest="bench", metavar="KIND", required=True)
    for kind in ("static", "dynamic", "novel"):
        p = kinds.add_parser(kind, help=f"the {kind} experiment")
        benched = names(benched=True)
        p.add_argument("--algos", type=_algos, default=list(benched),
                       help="comma-separated methods (default: the non-learned ones: "
                            + ",".join(benched) + ")")
        p.add_argument("--quick", action="store_true", help="reduced size (the test suite's)")
        p.add_argument("--out", default="results", help="output folder")
        p.add_argument("--model", default=None, help=MODEL_HELP)
        if kind == "static":
            p.add_argument("--rounds", type=positive, default=20, help="rounds per method")
            p.add_argument("--per-round", "--budget", dest="budget", metavar="B", type=nonneg,
                           default=0,
                           help="KS-COAL: received chains a robot extends per round, first "
                                "in first out (0 = all)")
            p.add_argument("--problem", default=None, help="a problem file instead of the snapshot")
            p.add_argument("--snapshots", type=_snapshots, default=None,
                           help="SEED:STEP,... of the default scene (default: "
                                "1:30,2:60,3:90,4:120,5:150; --quick: the first two)")
            p.add_argument("--start", choices=("idle", "previous"), default="idle",
                           help="start from all idle, or from the snapshot's previous solution")
        else:
            p.add_argument("--seeds", type=parse_seeds, default=None, help="default 0-9")
            p.add_argument("--steps", type=positive, default=None,
                           help="steps per episode (default: the scenario's, 200)")
            p.add_argument("--rounds", type=positive, default=None,
                           help="communication rounds per trigger (default: the scenario's, "
                                "20): the round budget")
            if kind == "novel":
                p.add_argument("--cases", type=_cases, default=None,
                               help="some of case1,case2,case3,case4 (default: all four)")
            where = p.add_mutually_exclusive_group()
            where.add_argument("--jobs", type=positive, default=None,
                               help="local worker processes (default: one per CPU, "
                                    f"{os.cpu_count() or 1} here)")
            where.add_argument("--scheduler", metavar="tcp://HOST:8786", default=None,
                               help=SCHEDULER_HELP)
    k = kinds.add_parser("kpays", help="where a longer chain budget k pays: KS1..KS3 "
                                       "against the exact optimum on small cut problems")
    k.add_argument("--seeds", type=parse_seeds, default=list(range(5)),
                   help="episodes the snapshots come from (default 0-4)")
    k.add_argument("--steps", type=_ints, default=[30, 60, 90, 120, 150],
                   help="snapshot steps of each seed (comma-separated)")
    k.add_argument("--per-snapshot", type=positive, default=9,
                   help="small problems cut from each snapshot")
    k.add_argument("--max-robots", type=positive, default=8,
                   help="robots per cut problem (the exact solver's reach)")
    k.add_argument("--max-assignments", type=positive, default=20_000,
                   help="the exhaustive search's size bound per problem")
    k.add_argument("--rounds", type=positive, default=400, help="enough to converge")
    k.add_argument("--out", default="results", help="output folder")
    a = kinds.add_parser("accel", help="acceleration on held-out triggers: each method's "
                                       "utility against rounds and messages (paper Fig. 5)")
    a.add_argument("--methods", type=_methods, default=None,
                   help="comma-separated (default: all: ks1..ks4, ks1_nu0, ks2_nu0, nac, "
                        "nac_head, nack, nacinit, hgan, greedy_ne, fast_max_sum, "
                        "oracle_chain, oracle_counterfactual)")
    a.add_argument("--seeds", type=parse_seeds, default=None,
                   help="episodes the triggers come from (default 20-22: held out from training "
                        "and the tables)")
    a.add_argument("--steps", type=positive, default=None, help="default: the scenario's")
    a.add_argument("--per-seed", type=positive, default=10_000,
                   help="at most this many triggers of each episode (its first)")
    a.add_argument("--rounds", type=positive, default=40,
                   help="rounds per method and trigger (the best known is taken over them)")
    a.add_argument("--jobs", type=positive, default=None,
                   help=f"worker processes, one episode each (default {os.cpu_count() or 1})")
    a.add_argument("--quick", action="store_true", help="reduced size (the test suite's)")
    a.add_argument("--model", default=None, help=MODEL_HELP)
    a.add_argument("--out", default="results", help="output folder")
    bu = kinds.add_parser("budget", help="the round budget: `bench dynamic --rounds R` runs "
                                          "of several R, NAC against each method")
    bu.add_argument("runs", nargs="+", help="the dynamic.json of one run per round budget")
    bu.add_argument("--out", default="results", help="output folder")
    m = kinds.add_parser("merge", help="one static, dynamic, novel or accel table from runs "
                                       "that hold different methods or cases")
    m.add_argument("runs", nargs="+",
                   help="the runs' JSON files (static.json, dynamic.json, novel.json or "
                        "accel.json)")
    m.add_argument("--out", required=True, help="output folder")
    m.add_argument("--replace", action="store_true",
                   help="a method (of a case) in several runs: take the last run's; the "
                        "merged file's `runs` says what each run lost")
    r = kinds.add_parser("report", help="write docs/results.md from the bench files")
    r.add_argument("--dir", default="results", help="the folder of the bench JSON files")
    r.add_argument("-o", "--output", default="docs/results.md", help="the page to write")
    f = kinds.add_parser("figures", help="check every measured figure of README.md and "
                                         "docs/*.md against the results file it links to")
    f.add_argument("--root", default=".", help="the checkout (default: here)")
    f.add_argument("--fix", action="store_true",
                   help="write each figure again from its JSON (after a rerun)")
    return {"bench": cmd_bench}


def cmd_bench(args: argparse.Namespace) -> int:
    from swarm.bench import dynamic, report, static

    if args.bench == "report":
        d = Path(args.dir)
        if not d.is_dir():
            raise SwarmError(f"no results folder {d} (run swarm bench static|dynamic|novel)")
        print(f"wrote {report.build_report(d, Path(args.output))}")
        return 0
    if args.bench == "figures":
        return _figures(Path(args.root), args.fix)
    if args.bench == "budget":
        from swarm.bench import budget

        md = budget.write_budget(budget.budget_table(_read_runs(args.runs)), Path(args.out))
        print(md.read_text())
        print(f"wrote {md.with_suffix('.json')} and its .md/.png beside it")
        return 0
    if args.bench == "merge":
        runs = _read_runs(args.runs)
        out = Path(args.out)
        if runs and runs[0].get("kind") == "static":
            data = static.merge_static(runs, args.replace)
            static.write_static(data, out)
        elif runs and runs[0].get("kind") == "accel":
            from swarm.bench import accel

            data = accel.write_accel(accel.merge_accel(runs, args.replace), out)
        else:
            data = dynamic.merge_runs(runs, args.replace)
            (dynamic.write_dynamic if data["kind"] == "dynamic" else dynamic.write_novel)(data, out)
        print(f"wrote {out / (data['kind'] + '.json')} and its table")
        return 0
    out = Path(args.out)
    command = "swarm " + " ".join(shlex.quote(a) for a in args.argv)
    if args.bench == "kpays":
        from swarm.bench import kpays

        kpays.run_kpays(args.seeds, args.steps, args.per_snapshot, args.max_robots,
                        args.max_assignments, args.rounds, out, command)
        print(f"wrote {out / 'kpays.json'} and kpays.md")
        return 0
    if args.bench == "accel":
        from swarm.bench import accel

        seeds = args.seeds if args.seeds is not None else ([20] if args.quick else
                                                            list(accel.SEEDS))
        accel.run_accel(args.methods or accel.METHODS, seeds,
                        args.steps or (12 if args.quick else None), args.rounds,
                        args.per_seed, args.jobs or os.cpu_count() or 1, args.quick,
                        args.model, out, command)
        print((out / "accel.md").read_text())
        print(f"wrote {out / 'accel.json'} and its .md/.png beside it")
        return 0
    if args.bench == "static":
        snaps = args.snapshots or (static.SNAPSHOTS[:2] if args.quick else static.SNAPSHOTS)
        data = static.run_static(args.algos, args.rounds, args.budget, args.quick, args.problem,
                                 snaps, out, args.start, command, args.model)
    else:
        seeds = args.seeds if args.seeds is not None else ([0, 1] if args.quick else
                                                            list(range(10)))
        steps = args.steps or (20 if args.quick else None)
        jobs = args.jobs or os.cpu_count() or 1
        if args.bench == "novel":
            data = dynamic.run_novel(args.algos, seeds, steps, jobs, args.quick, out,
                                     args.scheduler, args.model,
                                     args.cases or dynamic.NOVEL_CASES, args.rounds)
        else:
            data = dynamic.run_dynamic(args.algos, seeds, steps, jobs, args.quick, out,
                                       args.scheduler, args.model, args.rounds)
    data["command"] = command
    js = out / f"{args.bench}.json"
    js.write_text(json.dumps(data, indent=1) + "\n")
    print((out / f"{args.bench}.md").read_text())
    print(f"wrote {js} and its .md/.png beside it")
    return 0


def _figures(root: Path, fix: bool) -> int:
    from swarm.bench import figures

    docs = figures.docs(root)
    if not docs:
        raise SwarmError(f"{root} has no README.md or docs/*.md")
    if fix:
        print(f"rewrote {figures.fix(docs)} figures from their JSON")
    found, bad = figures.check(docs)
    for m in bad:
        print(m)
    print(f"{len(found)} linked figures in {len(docs)} docs, {len(bad)} that disagree with "
          "their JSON")
    return 1 if bad else 0
