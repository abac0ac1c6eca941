"""`swarm bench budget`: the accelerator's worth as the round budget shrinks.

Its input is `swarm bench dynamic --rounds R` runs, one per budget R, each of the same
seeds, steps and commit: for example

    for R in 1 2 3 5 20; do
      swarm bench dynamic --rounds $R --algos nac,nacinit,ks1,ks2,ks3,greedy_ne --out results/r$R
    done
    swarm bench budget results/r*/dynamic.json --out results

It writes budget.json, budget.md (per R: each method's mean utility, captures and score,
and NAC minus each, paired by seed, with its 95% bootstrap interval) and budget.png
(utility and captures against R, mean over the seeds with a 95% bootstrap interval of the
mean as error bars).
"""
from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from swarm.bench.dynamic import PAIRED, REFERENCE, paired_differences
from swarm.bench.harness import (
    bootstrap,
    format_ci,
    markdown_table,
    method_colour,
    pyplot,
    seed_span,
)
from swarm.errors import SwarmError


def budget_table(runs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """One record of dynamic runs that differ in their round budget alone: per budget, the
    mean of each metric in `PAIRED` with a bootstrap interval, and the paired differences
    of `REFERENCE` against each method."""
    if not runs:
        raise SwarmError("no runs: give the dynamic.json of one run per round budget")
    first = runs[0]
    for r in runs:
        if r.get("kind") != "dynamic":
            raise SwarmError(f"a {r.get('kind')} run is not a dynamic run")
        same = ("seeds", "steps", "scenario")
        if any(r.get(k) != first.get(k) for k in same):
            raise SwarmError("the runs must share their seeds, steps and scenario")
        if r["machine"].get("commit") != first["machine"].get("commit"):
            raise SwarmError("the runs must come from one commit "
                             f"({r['machine'].get('commit')} and {first['machine'].get('commit')})")
    budgets = [int(r.get("rounds", 20)) for r in runs]
    if len(set(budgets)) != len(budgets):
        raise SwarmError(f"two runs of one round budget ({sorted(budgets)})")
    rows: dict[str, Any] = {}
    for rounds, run in sorted(zip(budgets, runs, strict=True), key=lambda x: x[0]):
        eps = run["episodes"]
        means = {a: {m: bootstrap(np.array([e[m] for e in es], dtype=np.float64))
                     for m in PAIRED} for a, es in eps.items()}
        rows[str(rounds)] = {"means": means, "paired": paired_differences(eps),
                             "command": run.get("command", "")}
    return {"kind": "budget", "reference": REFERENCE, "seeds": first["seeds"],
            "steps": first["steps"], "scenario": first["scenario"], "machine": first["machine"],
            "budgets": rows}


def write_budget(data: dict[str, Any], out: Path) -> Path:
    """budget.json, .md and .png in `out`; the .md's path."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "budget.json").write_text(json.dumps(data, indent=1) + "\n")
    ref = data["reference"]
    parts = [(f"Round budget per trigger: {data['scenario']}, seeds "
             f"{seed_span(data['seeds'])}, {data['steps']} steps, commit "
             f"{data['machine'].get('commit')}. Means over the seeds with a 95% bootstrap "
             f"interval; {ref} minus each, paired by seed (an interval that excludes zero "
             "is a difference; one that contains it is level).")]
    for rounds, row in data["budgets"].items():
        table = [[a, *(_mean_ci(m[k]) for k in PAIRED),
                  *(format_ci(row["paired"][a][k]) if a in row["paired"] else "-"
                    for k in PAIRED)]
                 for a, m in row["means"].items()]
        parts.append(f"### R = {rounds} rounds a trigger\n\n" + markdown_table(
            ["method", *PAIRED, *(f"{ref} - it: {k}" for k in PAIRED)], table))
    md = out / "budget.md"
    md.write_text("\n\n".join(parts) + "\n")
    _plot(data, out / "budget.png")
    return md


def _mean_ci(v: Sequence[float]) -> str:
    mean, lo, hi = v
    return f"{mean:.1f} [{lo:.1f}, {hi:.1f}]"


def _plot(data: dict[str, Any], path: Path) -> None:
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    budgets = sorted(data["budgets"], key=int)
    methods = list(data["budgets"][budgets[0]]["means"])
    for ax, metric in zip(axes, ("utility", "captures"), strict=True):
        for j, a in enumerate(methods):
            xs, ys, lo, hi = [], [], [], []
            for r in budgets:
                m = data["budgets"][r]["means"].get(a)
                if m is None:
                    continue
                mean, low, high = m[metric]
                xs.append(int(r) * (1.0 + 0.025 * (j - len(methods) / 2)))  # apart a little
                ys.append(mean)
                lo.append(mean - low)
                hi.append(high - mean)
            ax.errorbar(xs, ys, yerr=[lo, hi], marker="o", capsize=3, label=a,
                        color=method_colour(j))
        ax.set(xscale="log", xlabel="rounds per trigger (R)", ylabel=f"{metric} (episode)",
               title=f"{metric}: mean over {len(data['seeds'])} seeds, 95% interval")
        ax.set_xticks([int(r) for r in budgets], [r for r in budgets])
    axes[1].legend(loc="center left", bbox_to_anchor=(1.02, 0.5))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


__all__ = ["budget_table", "write_budget"]
