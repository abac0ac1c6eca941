"""`swarm bench kpays`: where a longer chain budget k pays, against the exact optimum.

Small problems are cut from snapshots of the dynamic scene, each at most `max_robots` SWATs
that compete for the same targets and clusters, small enough for the exhaustive solver
(`swarm.coalition.exact`). On each, KS-COAL with k = 1, 2, 3 runs to convergence from
all idle; the table gives the share of problems where each reaches the optimum, and the
mean utility gap, for each capture utility (`tasks.capture_utility`). K-serial stability
with k = 1 is Nash stability: a problem where KS1 falls short of the optimum and KS2 or
KS3 reaches it is one where coordinated switches of several robots pay.

How a problem is cut (`cut`): start from a SWAT that can take a capture task; add, nearest
first, SWATs that share a capable task with those already in, while the exhaustive
search stays within `max_assignments`; keep the tasks those robots can take, restricted
to those robots. The radio graph is made complete, so that the study measures the chain
budget, not the radio range.
"""
from __future__ import annotations

import dataclasses
import itertools
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from swarm.bench.harness import machine, markdown_table, mean_std, write_outputs
from swarm.coalition.algorithms import solve
from swarm.coalition.exact import search_size, solve_exact
from swarm.config import ScenarioCfg, load_scenario
from swarm.episode import snapshot_problem
from swarm.model.problem import CoalitionProblem
from swarm.tasks import problem_from_json
from swarm.tasks.kinds import task_ref

UTILITIES = ("time", "safe_region")
KS = (1, 2, 3)
GAP = 1e-9  # a run reaches the optimum when it is within this of it


def cut(problem: CoalitionProblem, centre: int, max_robots: int,
        max_assignments: int) -> CoalitionProblem | None:
    """The sub-problem around robot index `centre` (see the module docstring), or None
    when it has fewer than two robots or no capture task."""
    from swarm.model.problem import problem_to_json

    data = problem_to_json(problem)
    robots = problem.robots
    xy = np.array([r.pose[:2] if r.pose is not None else (np.nan, np.nan) for r in robots])
    chosen = [centre]
    tasks = set(robots[centre].tasks)
    while len(chosen) < max_robots:
        near = [i for i in np.argsort(np.hypot(*(xy - xy[centre]).T), kind="stable").tolist()
                if i not in chosen and robots[i].team == "swat"
                and tasks & set(robots[i].tasks)]
        added = False
        for i in near:
            trial = tasks | set(robots[i].tasks)
            opts = [len([t for t in robots[j].tasks if t in trial]) + 1 for j in chosen + [i]]
            if int(np.prod(opts)) <= max_assignments:
                chosen.append(i)
                tasks = trial
                added = True
                break
        if not added:
            break
    ids = {problem.tasks[m].id for m in tasks}
    if len(chosen) < 2 or not any(task_ref(t)[0] == "capture" for t in ids):
        return None
    keep = {robots[i].id for i in chosen}
    sub = {"format": data["format"],
           "robots": [dict(r, tasks=[t for t in r["tasks"] if t in ids])
                      for r in data["robots"] if r["id"] in keep],
           "tasks": [t for t in data["tasks"] if t["id"] in ids],
           "meta": {"cut_from": dict(problem.meta), "centre": robots[centre].id}}
    for r in sub["robots"]:
        r.pop("k", None)
    return problem_from_json(sub)


def problems(cfg: ScenarioCfg, seeds: Sequence[int], steps: Sequence[int], per_snapshot: int,
             max_robots: int, max_assignments: int) -> list[CoalitionProblem]:
    """Up to `per_snapshot` cut problems from each (seed, step) snapshot."""
    out = []
    for seed in seeds:
        for step in steps:
            snap = snapshot_problem(cfg, seed, step, algo="idle")
            centres = [i for i, r in enumerate(snap.robots) if r.team == "swat"
                       and any(task_ref(snap.tasks[m].id)[0] == "capture" for m in r.tasks)]
            rng = np.random.default_rng([seed, step])
            got = 0
            for c in rng.permutation(centres).tolist():
                p = cut(snap, c, max_robots, max_assignments)
                if p is not None:
                    out.append(p)
                    got += 1
                if got >= per_snapshot:
                    break
    return out


def study(problem: CoalitionProblem, rounds: int) -> dict[str, Any]:
    """The optimum and KS1..KS3 from all idle, to convergence, on one problem."""
    idle = dataclasses.replace(problem, initial=np.full(problem.n_robots, -1))
    t0 = time.perf_counter()
    _, opt = solve_exact(idle, limit=search_size(idle))
    row: dict[str, Any] = {"robots": problem.n_robots, "tasks": problem.n_tasks,
                           "optimum": opt, "exact_s": time.perf_counter() - t0}
    for k in KS:
        res = solve(idle, "ks", k=k, rounds=rounds)
        row[f"ks{k}"] = {"utility": res.utility, "optimal": res.utility >= opt - GAP,
                         "converged": res.converged, "messages": res.messages,
                         "rounds": res.rounds}
    return row


def run_kpays(seeds: Sequence[int], steps: Sequence[int], per_snapshot: int, max_robots: int,
              max_assignments: int, rounds: int, out_dir: Path,
              command: str = "") -> dict[str, Any]:
    base = load_scenario("default")
    data: dict[str, Any] = {"kind": "kpays", "machine": machine(), "command": command,
                            "seeds": list(seeds), "steps": list(steps),
                            "max_robots": max_robots, "max_assignments": max_assignments,
                            "rounds": rounds, "utilities": {}}
    data["summary"] = {}
    for name in UTILITIES:
        cfg = dataclasses.replace(base, tasks=dataclasses.replace(base.tasks,
                                                                  capture_utility=name))
        runs = [study(p, rounds) for p in problems(cfg, seeds, steps, per_snapshot,
                                                   max_robots, max_assignments)]
        data["utilities"][name] = runs
        data["summary"][name] = summarise(runs)
    table = kpays_table(data["summary"])
    write_outputs("kpays", data, table, out_dir)
    print(table)
    return data


def kpays_table(summary: dict[str, dict[str, Any]]) -> str:
    """The markdown table of `summarise`'s figures, a row per capture utility."""
    rows = [summary_row(name, s) for name, s in summary.items()]
    header = ["capture utility", "problems", "robots (mean)"] + \
        [f"KS{k} optimal" for k in KS] + [f"KS{k} gap" for k in KS] + \
        [f"KS{k} messages" for k in KS] + ["KS1 < KS2", "KS2 < KS3"]
    return markdown_table(header, rows)


def summarise(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """The figures of one capture utility's problems: per k the share reaching the optimum,
    the mean and largest relative gap to it and the mean messages, and how often a longer
    chain strictly improved on a shorter one (`ks1_below_ks2`, `ks2_below_ks3`)."""
    out: dict[str, Any] = {"problems": len(runs),
                           "robots_mean": mean_std([r["robots"] for r in runs])[0]}
    for k in KS:
        gaps = [(r["optimum"] - r[f"ks{k}"]["utility"]) / r["optimum"]
                for r in runs if r["optimum"] > 0]
        out[f"ks{k}"] = {
            "optimal_share": sum(r[f"ks{k}"]["optimal"] for r in runs) / max(len(runs), 1),
            "gap_mean": mean_std(gaps)[0], "gap_max": max(gaps, default=float("nan")),
            "messages_mean": mean_std([r[f"ks{k}"]["messages"] for r in runs])[0]}
    for a, b in itertools.pairwise(KS):
        out[f"ks{a}_below_ks{b}"] = sum(
            r[f"ks{b}"]["utility"] > r[f"ks{a}"]["utility"] + GAP for r in runs)
    return out


def summary_row(name: str, summary: dict[str, Any]) -> list[Any]:
    """One table row of `summarise`'s figures."""
    s = summary
    return [name, s["problems"], f"{s['robots_mean']:.1f}",
            *(f"{s[f'ks{k}']['optimal_share']:.1%}" for k in KS),
            *(f"{s[f'ks{k}']['gap_mean']:.2%}" for k in KS),
            *(f"{s[f'ks{k}']['messages_mean']:.0f}" for k in KS),
            s["ks1_below_ks2"], s["ks2_below_ks3"]]
