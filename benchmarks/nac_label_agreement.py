"""How determined is NAC's Init label? Two KS4 solves of each trigger, as the training data
makes them (swarm/learn/data.py: from the trigger's real start and from all idle), compared.

    .venv/bin/python benchmarks/nac_label_agreement.py [--seeds 124-126] [--steps 100] \
        [-o results/nac_labels.json]

The episodes are `swarm sim --algo ks4` of the default scene (the data's driver); at every
trigger both solves run with the episode's rounds and chain budget (`run_ks_coal`, k = 4 for
every robot). Per trigger it records the robots, the share of robots the two solves put on
the same task (idle included), both utilities, and the share the real start's solve leaves
where they were. The summary weights triggers by their robots, with bootstrap intervals over
triggers (95%, `swarm.bench.harness.bootstrap`; the triggers of one episode are not
independent, so the per-seed means are given too). Where two solves a fraction of a
percent apart in utility put half the robots on different tasks, the task of "the best
known" is not a function of the problem, and no network can predict it for every robot.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from swarm.bench.harness import bootstrap, machine
from swarm.coalition.klabel import CHAIN_K
from swarm.coalition.runner import run_ks_coal
from swarm.commands.sim_cmd import parse_seeds
from swarm.config import load_scenario
from swarm.episode import Coordination, Episode, InProcess
from swarm.model.problem import IDLE

LEVEL = 0.005  # "level": utilities within this share of each other (bench accel's target)


class TwoSolves(InProcess):
    """`swarm sim --algo ks4`, with the idle-start solve of each trigger beside it."""

    def __init__(self, cfg: Any, seed: int) -> None:
        super().__init__(cfg, f"ks{CHAIN_K}", seed)
        self.rows: list[dict[str, Any]] = []

    def coordinate(self, step: int, trigger: int, problem: Any, team: Any) -> Coordination:
        c, n = self.cfg.coordination, problem.n_robots
        ks = np.full(n, CHAIN_K, dtype=np.int64)
        real, idle = (run_ks_coal(problem, ks, c.rounds, start, team=team, algo=f"ks{CHAIN_K}",
                                  budget=c.chains_per_round)
                      for start in (problem.initial, np.full(n, IDLE, dtype=np.int64)))
        self.rows.append({"seed": self.seed, "step": step, "robots": n,
                          "agree": float(np.mean(real.assignment == idle.assignment)),
                          "utility_real": real.utility, "utility_idle": idle.utility,
                          "stay": float(np.mean(real.assignment == problem.initial))})
        return Coordination(real.assignment, real.messages, real.packets, real.rounds,
                            real.converged, real.wall_s)


def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    w = np.array([r["robots"] for r in rows], dtype=float)
    agree = np.array([r["agree"] for r in rows])
    ur, ui = (np.array([r[k] for r in rows]) for k in ("utility_real", "utility_idle"))
    gap = np.abs(ur - ui) / np.maximum(np.maximum(ur, ui), 1e-12)
    level = gap < LEVEL

    def weighted(mask: np.ndarray) -> list[float]:
        x = np.stack([agree[mask] * w[mask], w[mask]], axis=1)
        return bootstrap(x, stat=lambda a, axis=0: a[..., 0].sum(axis) / a[..., 1].sum(axis))

    seeds = sorted({r["seed"] for r in rows})
    return {"triggers": len(rows), "robot_rows": int(w.sum()),
            "agree": weighted(np.ones(len(rows), bool)),
            "level_triggers": int(level.sum()),
            "agree_when_level": weighted(level) if level.any() else None,
            "real_start_best_share": float(np.mean(ur >= ui)),
            "utility_gap_median": float(np.median(gap)),
            "stay": float(np.average([r["stay"] for r in rows], weights=w)),
            "agree_by_seed": {str(s): float(np.average(
                [r["agree"] for r in rows if r["seed"] == s],
                weights=[r["robots"] for r in rows if r["seed"] == s])) for s in seeds}}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=parse_seeds, default=[124, 125, 126],
                    help="episodes (default 124-126: the training data's held-out seeds)")
    ap.add_argument("--steps", type=int, default=100, help="steps per episode (the data's)")
    ap.add_argument("-o", "--output", default="results/nac_labels.json")
    args = ap.parse_args(argv)
    cfg = load_scenario("default")
    rows: list[dict[str, Any]] = []
    for seed in args.seeds:
        co = TwoSolves(cfg, seed)
        Episode(cfg, seed, co, algo=f"ks{CHAIN_K}", steps=args.steps).run()
        rows += co.rows
        print(f"seed {seed}: {len(co.rows)} triggers", file=sys.stderr, flush=True)
    s = summary(rows)
    out = {"machine": machine(), "command": "python benchmarks/nac_label_agreement.py " + " ".join(
        argv if argv is not None else sys.argv[1:]), "scenario": "default", "seeds": args.seeds,
        "steps": args.steps, "level": LEVEL, "summary": s, "triggers": rows,
        "notes": ("agree: share of robots the real start's KS4 solve and the all-idle start's "
                  "put on the same task (idle included), over triggers weighted by robots, "
                  "[mean, 2.5%, 97.5%] bootstrap over triggers; agree_when_level: the same on "
                  "the triggers whose two utilities are within `level` of each other; "
                  "real_start_best_share: triggers whose real-start solve is the best known "
                  "(the Init label); stay: robots the real-start solve leaves on their task.")}
    path = Path(args.output)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1) + "\n")
    a, lv = s["agree"], s["agree_when_level"]
    print(f"{s['triggers']} triggers: the two solves agree on {a[0]:.3f} [{a[1]:.3f}, {a[2]:.3f}] "
          f"of the robots; on the {s['level_triggers']} within {LEVEL:.1%} in utility: "
          + (f"{lv[0]:.3f} [{lv[1]:.3f}, {lv[2]:.3f}]" if lv else "none")
          + f"; the real start's is the best known on {s['real_start_best_share']:.1%}")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
