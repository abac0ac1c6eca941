"""`swarm sim` (in-process episodes) and `swarm snapshot` (a step's coalition problem)."""
from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from typing import Any

from swarm.bench.harness import progress
from swarm.bench.processors import digest, episode_figures
from swarm.coalition.algorithms import DEFAULT, names
from swarm.commands import add_parser
from swarm.commands.common import (
    MODEL_HELP,
    POLICY_HELP,
    format_totals,
    nonneg,
    positive,
    print_episode,
    use_policy,
)
from swarm.config import DENSITIES, DENSITY_HELP, ScenarioCfg, load_scenario
from swarm.episode import EpisodeResult, run_episode, snapshot_problem
from swarm.errors import SwarmError
from swarm.model.problem import save_problem

TOTAL_KEYS = ("captures", "taken", "preserved", "score", "utility", "messages", "packets",
              "coord_wall_s")


def parse_seeds(text: str) -> list[int]:
    """'3' -> [3]; '0-9' -> [0..9]; '1,4,7' -> [1, 4, 7]."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            if "-" in part:
                lo, hi = (int(x) for x in part.split("-", 1))
                if hi < lo:
                    raise ValueError
                seeds.extend(range(lo, hi + 1))
            else:
                seeds.append(int(part))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seeds like 0, 0-9 or 1,4,7; got {text!r}") \
            from None
    if any(s < 0 for s in seeds):
        raise argparse.ArgumentTypeError(f"seeds must be >= 0, got {text!r}")
    return seeds


def _scenario(args: argparse.Namespace) -> ScenarioCfg:
    cfg = load_scenario(args.scenario)
    if getattr(args, "robots", None) is not None:
        cfg = cfg.scaled(args.robots, getattr(args, "density", "fixed"))
    return cfg


def register(sub: Any) -> dict[str, Any]:
    sim_algos = tuple(a for a in names() if a != "exact")
    p = add_parser(sub, "sim")
    p.add_argument("--scenario", default="default", help="a shipped scenario name or a path")
    p.add_argument("--algo", choices=sim_algos, default=DEFAULT, metavar="ALGO",
                   help=f"how the defenders coordinate (default {DEFAULT}): "
                        f"{', '.join(sim_algos)}")
    p.add_argument("--k", type=positive, default=None,
                   help="every robot's chain budget, for the algorithms that take one (ks, "
                        "nac, nack); refused by the others")
    p.add_argument("--seeds", type=parse_seeds, default=[0], help="e.g. 0, 0-9 or 1,4,7")
    p.add_argument("--steps", type=positive, default=None, help="default: the scenario's")
    p.add_argument("--robots", type=positive, default=None,
                   help="scale the scenario's team mix to this many robots in all")
    p.add_argument("--density", choices=DENSITIES, default="fixed", help=DENSITY_HELP)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--digest", action="store_true",
                   help="print one line: a digest of the episodes' figures, wall times left "
                        "out, to compare two machines (docs/deploy.md)")
    p.add_argument("--model", default=None, help=MODEL_HELP)
    p.add_argument("--policy", default=None, help=POLICY_HELP)
    s = add_parser(sub, "snapshot")
    s.add_argument("--scenario", default="default", help="a shipped scenario or a TOML file")
    s.add_argument("--seed", type=nonneg, default=0, help="the episode's seed")
    s.add_argument("--step", type=nonneg, default=50,
                   help="the step whose problem is written")
    s.add_argument("--algo", choices=sim_algos, default=DEFAULT, metavar="ALGO",
                   help=f"how the defenders coordinate up to that step (default {DEFAULT})")
    s.add_argument("--robots", type=positive, default=None,
                   help="scale the scenario to this many robots")
    s.add_argument("-o", "--output", required=True, help="the problem file to write")
    return {"sim": cmd_sim, "snapshot": cmd_snapshot}


def _ticker(bar: Any) -> Callable[[int], None]:
    def tick(_step: int) -> None:
        bar.update(1)

    return tick


def cmd_sim(args: argparse.Namespace) -> int:
    cfg = _scenario(args)
    use_policy(args.policy)
    steps = args.steps or cfg.world.steps
    results: list[EpisodeResult] = []
    for seed in args.seeds:
        bar = progress(steps, f"{cfg.name} seed {seed}", unit="step", lines=False)
        res = run_episode(cfg, args.algo, seed, steps=steps, k=args.k, model=args.model,
                          on_step=None if bar is None else _ticker(bar))
        if bar:
            bar.close()
        results.append(res)
        if not (args.json or args.digest):
            print_episode(res)
    if args.digest:
        # one episode's digest is the one every results file records for its reference
        each = [episode_figures(r.as_dict()) for r in results]
        figures: object = each[0] if len(each) == 1 else each
        robots = cfg.swat.count + cfg.scout.count + cfg.target.count
        print(f"{digest(figures)}  swarm sim --algo {args.algo} --seeds "
              f"{','.join(map(str, args.seeds))} --steps {steps} ({cfg.name}, {robots} robots)")
        return 0
    totals = {key: sum(getattr(r, key) for r in results) for key in TOTAL_KEYS}
    if args.json:
        print(json.dumps({"scenario": cfg.name, "algo": args.algo, "steps": steps,
                          "episodes": [r.as_dict() for r in results], "total": totals}))
        return 0
    if len(results) > 1:
        print(f"total over {len(results)} seeds: " + format_totals(totals))
    print(f"episode finished: {cfg.name}, {cfg.swat.count} SWAT, {cfg.scout.count} SCOUT, "
          f"{cfg.target.count} TARGET, {steps} steps, coordination by {args.algo}")
    return 0


def cmd_snapshot(args: argparse.Namespace) -> int:
    cfg = _scenario(args)
    if args.step >= cfg.world.steps:
        raise SwarmError(f"--step {args.step} is past the episode ({cfg.world.steps} steps)")
    problem = snapshot_problem(cfg, args.seed, args.step, algo=args.algo)
    problem.meta.update({"scenario": cfg.name, "seed": args.seed})
    try:
        save_problem(problem, args.output)
    except OSError as e:
        raise SwarmError(f"cannot write {args.output} ({e.strerror})") from None
    print(f"wrote {args.output}: {problem.n_robots} robots, {problem.n_tasks} tasks "
          f"(step {args.step}, seed {args.seed})")
    return 0
