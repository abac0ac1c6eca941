"""`swarm bench static`: every algorithm on fixed problems, utility against rounds and time.

The paper's Fig. 5: all methods get the same communication rounds on the same static
problem, a snapshot of the dynamic scene; here on several snapshots (`SNAPSHOTS`, the rule
below), reported as mean and std over them, and, where NAC ran, as NAC minus each method per
snapshot (`paired`: the mean difference of utility and of utility over the best method,
with a 95% bootstrap interval over snapshots, and the snapshots on which NAC is higher,
level and lower).
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from swarm.bench.harness import (
    bootstrap,
    format_ci,
    machine,
    markdown_table,
    mean_std,
    merge_owners,
    method_colour,
    pyplot,
    slanted_labels,
    write_outputs,
)
from swarm.coalition.algorithms import solve
from swarm.config import load_scenario
from swarm.episode import snapshot_problem
from swarm.errors import SwarmError
from swarm.model.problem import IDLE, CoalitionProblem, load_problem, problem_to_json
from swarm.model.team import TeamUtility


def problem_digest(problem: CoalitionProblem) -> str:
    """12 hex digits of the problem's file form: two runs solved the same problem iff equal."""
    text = json.dumps(problem_to_json(problem), sort_keys=True, default=float)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def static_problem(quick: bool, problem_file: str | None, seed: int, step: int,
                   start: str = "idle") -> tuple[CoalitionProblem, dict[str, Any]]:
    """The fixed problem: a file, or the default scene's snapshot at `step`.

    start="idle" clears the snapshot's initial assignment (the previous solution) so that
    every method solves the problem from scratch, as in the paper's convergence figure;
    start="previous" keeps it."""
    if problem_file:
        problem = load_problem(problem_file)
        meta: dict[str, Any] = {"problem": problem_file}
    else:
        cfg = load_scenario("default")
        if quick:
            cfg, step = cfg.scaled(40), min(step, 20)
        meta = {"scenario": cfg.name, "robots": cfg.swat.count + cfg.scout.count,
                "seed": seed, "step": step}
        problem = snapshot_problem(cfg, seed, step, algo=SNAPSHOT_ALGO)
    meta["start"] = start
    if start == "idle":
        problem = dataclasses.replace(problem, initial=np.full(problem.n_robots, IDLE))
    return problem, meta


# The snapshots of the static bench: different seeds and moments of the dynamic episode of
# the default scene (driven by `SNAPSHOT_ALGO` up to the step), one per seed, later
# moments for later seeds, so that the set spans the start of an episode (few known
# targets, clusters not yet estimated) to its busy middle and end.
SNAPSHOTS = ((1, 30), (2, 60), (3, 90), (4, 120), (5, 150))
SNAPSHOT_ALGO = "greedy_ne"


def static_problems(quick: bool, problem_file: str | None, snapshots: Sequence[tuple[int, int]],
                    start: str) -> list[tuple[CoalitionProblem, dict[str, Any]]]:
    """The fixed problems: one file, or the default scene's snapshots."""
    if problem_file:
        return [static_problem(quick, problem_file, 0, 0, start)]
    return [static_problem(quick, None, seed, step, start) for seed, step in snapshots]


def run_static(algos: Sequence[str], rounds: int, budget: int, quick: bool = False,
               problem_file: str | None = None,
               snapshots: Sequence[tuple[int, int]] = SNAPSHOTS,
               out_dir: Path = Path("results"), start: str = "idle",
               command: str = "", model: str | None = None) -> dict[str, Any]:
    """Every algorithm on every fixed problem with the same round budget; per method the
    mean and std over the problems of utility (and of utility over the best method's on
    the same problem), messages, packets, rounds and wall time, and the curves."""
    problems = static_problems(quick, problem_file, snapshots, start)
    per: list[dict[str, Any]] = []
    for problem, meta in problems:
        start_u = TeamUtility(problem).rho(problem.initial)
        runs: dict[str, Any] = {}
        for algo in algos:
            res = solve(problem, algo, rounds=rounds, seed=int(meta.get("seed", 0)),
                        budget=budget, model=model)
            runs[algo] = {"utility": res.utility, "converged": res.converged,
                          "consensus": res.consensus, "rounds": res.rounds,
                          "messages": res.messages, "packets": res.packets,
                          "wall_s": res.wall_s, "history": res.history}
        per.append({"problem": meta, "n_robots": problem.n_robots, "n_tasks": problem.n_tasks,
                    "digest": problem_digest(problem), "initial_utility": start_u,
                    "runs": runs})
    data = {"kind": "static", "machine": machine(quick), "command": command,
            "snapshot_rule": "default scene, (seed, step) in " + str(list(snapshots))
                             + f", driven by {SNAPSHOT_ALGO}; start {start}",
            "rounds": rounds, "budget": budget, "problems": per}
    return write_static(data, out_dir)


def write_static(data: dict[str, Any], out_dir: Path) -> dict[str, Any]:
    """The summary (each method against the best of all on each problem), the table and
    the plot of a static run's problems; writes them beside the JSON. Returns `data`."""
    per = data["problems"]
    algos = list(per[0]["runs"]) if per else []
    best = [max(r["utility"] for r in p["runs"].values()) for p in per]  # per snapshot
    summary = {algo: _summary(algo, per, best) for algo in algos}
    data["summary"] = summary
    data["paired"] = paired = _paired(per, algos, np.array(best))
    rows = [[a, _pm(v["utility"]), _pm(v["relative"], ".3f"), f"{v['converged']}/{len(per)}",
             _pm(v["rounds"], ".1f"), _pm(v["messages"], ".0f"), _pm(v["packets"], ".0f"),
             _pm(v["wall_s"], ".2f")] for a, v in summary.items()]
    table = markdown_table(["algo", "utility", "utility / best", "converged", "rounds",
                            "messages", "packets", "wall s"], rows)
    if paired:
        table += (f"\n\n{REFERENCE.upper()} minus each, paired by snapshot ({len(per)} "
                  "snapshots; 95% bootstrap intervals; higher / level / lower: the snapshots "
                  f"on which {REFERENCE.upper()}'s utility is above, equal to within "
                  f"{LEVEL:g}, below the method's):\n\n" + markdown_table(
                      ["algo", "utility", "utility / best", "higher / level / lower"],
                      [[a, format_ci(v["utility"], ".4f"), format_ci(v["relative"], ".4f"),
                        "{} / {} / {}".format(*v["wins"])] for a, v in paired.items()]))
    write_outputs("static", data, table, out_dir, _plot(per, algos))
    return data


def merge_static(runs: Sequence[dict[str, Any]], replace: bool = False) -> dict[str, Any]:
    """One static table from runs of the same problems, rounds and budget that hold
    different methods (`replace`: a later run's method replaces an earlier run's); the
    ratio to the best is taken over all the methods merged. `runs` in the result lists each
    run's command and machine, and under `replaced` what a later run replaced."""
    first = runs[0]
    for r in runs:
        if r.get("kind") != "static":
            raise SwarmError("runs to merge must be of one kind")
        if (r["rounds"], r["budget"], r["snapshot_rule"]) != (first["rounds"], first["budget"],
                                                              first["snapshot_rule"]) \
                or [p["problem"] for p in r["problems"]] != [p["problem"] for p in first["problems"]]:
            raise SwarmError("static runs to merge must hold the same problems, rounds and "
                             "budget")
    for r in runs:  # the same snapshot rule made other problems (other code or libraries)
        for mine, theirs in zip(first["problems"], r["problems"]):
            if "digest" in mine and "digest" in theirs and mine["digest"] != theirs["digest"] \
                    or (mine["n_robots"], mine["n_tasks"]) != (theirs["n_robots"],
                                                               theirs["n_tasks"]):
                raise SwarmError(f"static runs to merge hold different problems for "
                                 f"{mine['problem']}: run them again at one commit")
    problems: list[dict[str, Any]] = [dict(p, runs={}) for p in first["problems"]]
    owner, history = merge_owners(
        runs, lambda r: [(algo, algo) for algo in (r["problems"][0]["runs"]
                                                   if r["problems"] else ())], replace)
    for algo, n in owner.items():
        for mine, theirs in zip(problems, runs[n]["problems"]):
            mine["runs"][algo] = theirs["runs"][algo]
    out = {k: v for k, v in first.items() if k not in ("notes", "summary")}
    out["problems"] = problems
    out["runs"] = history
    out["command"] = "; ".join(h.get("command", "") for h in history)
    return out


REFERENCE = "nac"  # the method the paired differences are taken from
LEVEL = 1e-9  # utilities this close on a snapshot count as level there


def _paired(per: list[dict[str, Any]], algos: Sequence[str], best: np.ndarray,
            ) -> dict[str, Any]:
    """NAC minus each other method, per snapshot (module docstring; `best`: the best
    method's utility on each); {} without NAC."""
    if REFERENCE not in algos or not per:
        return {}
    ref = np.array([p["runs"][REFERENCE]["utility"] for p in per])
    out: dict[str, Any] = {}
    for algo in algos:
        if algo == REFERENCE:
            continue
        other = np.array([p["runs"][algo]["utility"] for p in per])
        diff = ref - other
        # over the best method's utility on each snapshot (a snapshot nobody scores on: 0)
        rel = np.where(best > 0, diff / np.where(best > 0, best, 1.0), 0.0)
        out[algo] = {"snapshots": len(per), "utility": bootstrap(diff),
                     "relative": bootstrap(rel),
                     "wins": [int((diff > LEVEL).sum()), int((np.abs(diff) <= LEVEL).sum()),
                              int((diff < -LEVEL).sum())]}
    return out


def _pm(ms: tuple[float, float], fmt: str = ".4g") -> str:
    return f"{ms[0]:{fmt}} ± {ms[1]:{fmt}}"


def _summary(algo: str, per: list[dict[str, Any]], best: list[float]) -> dict[str, Any]:
    runs = [p["runs"][algo] for p in per]
    return {key: mean_std([r[key] for r in runs])
            for key in ("utility", "messages", "packets", "rounds", "wall_s")} | {
        "relative": mean_std([r["utility"] / b if b > 0 else 1.0 for r, b in zip(runs, best)]),
        "converged": sum(bool(r["converged"]) for r in runs)}


def _curve(h: list[dict[str, float]], start: float, rounds: int, key: str) -> np.ndarray:
    """A run's `key` after each round 0..rounds, held after it stopped."""
    vals = [start] + [x[key] for x in h]
    vals += [vals[-1]] * (rounds + 1 - len(vals))
    return np.asarray(vals[:rounds + 1], dtype=float)


def _plot(per: list[dict[str, Any]], algos: Sequence[str]) -> Any:
    """Mean over the problems of utility / best against rounds and against wall time,
    and messages per method; a method without rounds (idle, hgan) is a dashed level."""
    plt = pyplot()
    fig, ax = plt.subplots(1, 3, figsize=(15, 4))
    rounds = max(len(p["runs"][a]["history"]) for p in per for a in algos)
    for j, algo in enumerate(algos):
        style = {"color": method_colour(j), "label": algo}
        best = [max(max(r["utility"] for r in p["runs"].values()), 1e-12) for p in per]
        if not any(p["runs"][algo]["history"] for p in per):
            # no rounds (idle, hgan: decided at once): its final utility, as a level
            level = float(np.mean([p["runs"][algo]["utility"] / b for p, b in zip(per, best)]))
            ax[0].axhline(level, linestyle="--", linewidth=1, **style)
            ax[1].axhline(level, linestyle="--", linewidth=1, color=style["color"])
            continue
        util = np.mean([_curve(p["runs"][algo]["history"], p["initial_utility"], rounds,
                               "utility") / b for p, b in zip(per, best)], axis=0)
        wall = np.mean([_curve(p["runs"][algo]["history"], 0.0, rounds, "wall_s")
                        for p in per], axis=0)
        ax[0].plot(np.arange(rounds + 1), util, **style)
        ax[1].plot(wall, util, color=style["color"])
    ax[0].set(xlabel="communication round", ylabel="team utility / best method's",
              title=f"utility vs rounds (mean over {len(per)} problems)")
    ax[1].set(xlabel="wall time (s)", ylabel="team utility / best method's",
              title="utility vs time")
    ax[1].set_xscale("symlog", linthresh=0.01)
    ax[1].set_xlim(left=0.0)
    # a method that sends nothing (idle, hgan) has no bar on the log axis, and says so
    names = list(algos)
    msgs = [float(np.mean([p["runs"][a]["messages"] for p in per])) for a in names]
    sent = [m for m in msgs if m > 0]
    ax[2].bar(names, [m if m > 0 else np.nan for m in msgs])
    floor = min(sent) if sent else 1.0
    for x, m in enumerate(msgs):
        if m <= 0:
            ax[2].annotate("none sent", (x, floor), rotation=90, ha="center", va="bottom",
                           fontsize=7)
    ax[2].set_xticks(range(len(names)), names)
    ax[2].set_xlim(-0.5, len(names) - 0.5)  # a method with no bar keeps its place
    ax[2].set(yscale="log" if sent else "linear",
              ylabel="messages (mean over the problems" + (", log)" if sent else ")"),
              title="messages per method")
    slanted_labels(ax[2])
    fig.legend(*ax[0].get_legend_handles_labels(), loc="center left",
               bbox_to_anchor=(1.0, 0.5), fontsize=8)
    fig.tight_layout()
    return fig
