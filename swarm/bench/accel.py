"""`swarm bench accel`: how fast each method reaches a good assignment on held-out triggers
(the paper's Fig. 5: team utility against communication rounds).

The triggers are replayed from dynamic episodes of the default scene driven by KS2, with
seeds that no training data (100-109), tuning (30) or table (0-9) uses; each trigger's
problem is taken as the episode met it, from its real start (the previous solution).
Every method then solves every trigger for `rounds` rounds (no early stop past
convergence matters: a converged run holds its figures), with the episode's chain budget
per round:

- KS1..KS4 from the previous solution, KS1 and KS2 from the network's nu0;
- NAC, NACK, NACInit, HGAN, GreedyNE, FastMaxSum;
- `nac_head`: NAC's start with the K head's k_i in place of NAC's growing budget (NAC as
  it was before the head was dropped from it): what the head would add;
- `nac_k1`: NAC's start with k = 1 for every robot, no growing (NAC before the budget
  grew): what the growing adds;
- `oracle_chain`, `oracle_counterfactual`: the network's nu0 with a K *label*
  (`swarm.coalition.klabel`, taken from the real start as the training data takes it) in
  place of the K head's output: how much a perfect K head of that label could add.

Two utilities are recorded after each round: `best`, the highest rho any robot holds as
its best (the anytime figure: it never falls), and `executed`, rho of what the team would
do if the rounds stopped there (each robot its own task from its own best; it can fall
while robots disagree). Per trigger the *best known* is the highest utility any method
reached within the rounds; a method *reaches* it at the first round its executed utility
is within `TARGET` of it. Paired differences (NAC minus each) carry 95% bootstrap
intervals over the triggers.
"""
from __future__ import annotations

import os
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from swarm.bench.harness import (
    bootstrap,
    format_ci,
    machine,
    markdown_table,
    method_colour,
    pyplot,
    write_outputs,
)
from swarm.coalition.algorithms import algorithm, names, solve
from swarm.coalition.klabel import LABELS, k_labels
from swarm.coalition.result import SolveResult
from swarm.coalition.runner import run_ks_coal
from swarm.config import ScenarioCfg, load_scenario
from swarm.episode import Coordination, Episode, InProcess
from swarm.model.problem import IDLE, CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.nac.algorithms import NAC, NACK, better_start, nac_start
from swarm.schedule import trigger_seed

SEEDS = (20, 21, 22)  # held out: training uses 100-109, tuning 30, the tables 0-9
DRIVER = "ks2"  # the algorithm the episodes that yield the triggers run
ROUNDS = 40
AT = (1, 2, 3, 5, 10, 20)  # round budgets of the table
TARGET = 0.995  # reached: within 0.5% of the best known
ORACLES = {f"oracle_{name}": name for name in LABELS}  # method -> the K label it runs with
# NAC's ablations, which are not algorithms of the registry (`run_method` runs them): KS1
# and KS2 from the network's nu_0, NAC's start with the K head's k_i or with k = 1
ABLATIONS = ("ks1_nu0", "ks2_nu0", "nac_head", "nac_k1")
# the table's methods: the KS family's fixed budgets, the ablations, the NAC family, the
# baselines and the oracles
METHODS = (*(n for n in names(family="ks") if algorithm(n).fixed_k), *ABLATIONS,
           *names(family="nac"), *names(family="baseline"), *ORACLES)
REFERENCE = "nac"  # the paired differences are this method minus each


class Recording(InProcess):
    """`InProcess` with the driver that keeps every trigger's problem (its real start)."""

    def __init__(self, cfg: ScenarioCfg, seed: int) -> None:
        super().__init__(cfg, DRIVER, seed)
        self.triggers: list[tuple[int, CoalitionProblem]] = []

    def coordinate(self, step: int, trigger: int, problem: CoalitionProblem,
                   team: TeamUtility) -> Coordination:
        self.triggers.append((step, problem))
        return super().coordinate(step, trigger, problem, team)


def triggers_of(cfg: ScenarioCfg, seed: int, steps: int | None) -> list[tuple[int, CoalitionProblem]]:
    """(step, problem) of every trigger of the driver's episode of `seed`."""
    rec = Recording(cfg, seed)
    Episode(cfg, seed, rec, algo=DRIVER, steps=steps).run()
    return rec.triggers


def run_method(method: str, problem: CoalitionProblem, cfg: ScenarioCfg, seed: int,
               rounds: int, model: str | None = None) -> tuple[SolveResult, np.ndarray]:
    """One method on one trigger's problem, as the table runs it; and the assignment it
    started from (what the team executes before its first round)."""
    team = TeamUtility(problem)
    budget = cfg.coordination.chains_per_round
    if method in ("nac_head", "nac_k1"):  # NAC's start with the K head's k_i (NAC before
        # the head was dropped from it) or with k = 1 (before the budget grew): NAC minus
        # each is what the head would add, and what the growing adds
        ks, _, nu0, think = nac_start(problem, NACK if method == "nac_head" else NAC,
                                      1 if method == "nac_k1" else None, seed, team, model)
        start = better_start(team, problem.initial, nu0)
        res = run_ks_coal(problem, ks, rounds, start, team=team, algo=method, budget=budget)
        res.wall_s += think
        return res, start
    if method in ("ks1_nu0", "ks2_nu0", *ORACLES):
        _, _, nu0, think = nac_start(problem, NAC, None, seed, team, model)
        if method in ORACLES:  # labelled as the training data is, from the real start
            ks = k_labels(problem, team, problem.initial, rounds=cfg.coordination.rounds,
                          budget=budget).of(ORACLES[method])
        else:
            fixed = algorithm(method.removesuffix("_nu0")).fixed_k  # KS1 or KS2 from nu_0
            assert fixed is not None
            ks = np.full(problem.n_robots, fixed, dtype=np.int64)
        res = run_ks_coal(problem, ks, rounds, nu0, team=team, algo=method, budget=budget)
        res.wall_s += think
        return res, nu0
    res = solve(problem, method, rounds=rounds, seed=seed, team=team, budget=budget,
                model=model)
    start = problem.initial
    if "initial" in res.extra:  # the NAC family says where it started (robot id -> task id)
        task = problem.task_by_id
        start = np.array([task.get(res.extra["initial"][str(r.id)], IDLE)
                          for r in problem.robots], dtype=np.int64)
    return res, start


def curves(res: SolveResult, start: float, rounds: int) -> dict[str, list[float]]:
    """Per round 0..rounds: best held, executed utility and messages, from `start` (the
    utility of the method's own start) and held after the run stopped (a method without
    rounds, HGAN, holds its utility from round 0)."""
    h = res.history
    if not h:
        return {"best": [res.utility] * (rounds + 1), "executed": [res.utility] * (rounds + 1),
                "messages": [float(res.messages)] * (rounds + 1)}
    out: dict[str, list[float]] = {}
    for key, name, first in (("best", "best", start), ("utility", "executed", start),
                             ("messages", "messages", 0.0)):
        vals = [first] + [float(x[key]) for x in h]
        vals += [vals[-1]] * (rounds + 1 - len(vals))
        out[name] = vals[:rounds + 1]
    out["best"] = list(np.maximum.accumulate(np.maximum(out["best"], start)))
    return out


def _job(args: tuple[ScenarioCfg, int, int | None, Sequence[str], int, int, str | None]
         ) -> list[dict[str, Any]]:
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    cfg, seed, steps, methods, rounds, limit, model = args
    out = []
    for step, problem in triggers_of(cfg, seed, steps)[:limit]:
        team = TeamUtility(problem)
        start = team.rho(problem.initial)
        runs: dict[str, Any] = {}
        for m in methods:
            t0 = time.perf_counter()
            res, first = run_method(m, problem, cfg, trigger_seed(seed, step), rounds, model)
            runs[m] = curves(res, team.rho(first), rounds) | {
                "rounds": res.rounds, "converged": res.converged,
                "wall_s": time.perf_counter() - t0}
        out.append({"seed": seed, "step": step, "robots": problem.n_robots,
                    "tasks": problem.n_tasks, "start": start, "runs": runs})
    return out


def run_accel(methods: Sequence[str] = METHODS, seeds: Sequence[int] = SEEDS,
              steps: int | None = None, rounds: int = ROUNDS, per_seed: int = 10_000,
              jobs: int = 1, quick: bool = False, model: str | None = None,
              out_dir: Path = Path("results"), command: str = "") -> dict[str, Any]:
    """Replay the seeds' episodes, solve each trigger with every method, write
    results/accel.json, .md and .png; the data."""
    cfg = load_scenario("default")
    if quick:
        cfg = cfg.scaled(24)
    work = [(cfg, s, steps, tuple(methods), rounds, per_seed, model) for s in seeds]
    if jobs <= 1:
        per = [t for w in work for t in _job(w)]
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            per = [t for ts in pool.map(_job, work) for t in ts]
    data = {"kind": "accel", "machine": machine(quick), "command": command, "scenario": cfg.name,
            "driver": DRIVER, "seeds": list(seeds), "steps": steps or cfg.world.steps,
            "rounds": rounds, "target": TARGET, "triggers": per}
    write_accel(data, out_dir)
    return data


def merge_accel(runs: Sequence[dict[str, Any]], replace: bool = False) -> dict[str, Any]:
    """One acceleration table from runs of different methods over the same triggers (the
    same seeds, episodes' steps, rounds and target, so the same (seed, step) problems):
    each method from one run, unless `replace` (the later run's). The best known is taken
    again over every method of the merge."""
    from swarm.bench.harness import merge_owners
    from swarm.errors import SwarmError

    if not runs:
        raise SwarmError("nothing to merge")
    same = ("seeds", "steps", "rounds", "target", "scenario", "driver")
    first = runs[0]
    for r in runs:
        if r.get("kind") != "accel" or any(r.get(k) != first.get(k) for k in same):
            raise SwarmError("accel runs to merge must have the same " + ", ".join(same))
        if [(t["seed"], t["step"]) for t in r["triggers"]] != \
                [(t["seed"], t["step"]) for t in first["triggers"]]:
            raise SwarmError("accel runs to merge must hold the same triggers (--per-seed)")
    owner, history = merge_owners(
        runs, lambda r: [(m, m) for m in (r["triggers"][0]["runs"] if r["triggers"] else ())],
        replace)
    out = {k: v for k, v in first.items() if k not in ("notes", "summary")}
    out["triggers"] = [dict(t, runs={m: runs[n]["triggers"][j]["runs"][m]
                                     for m, n in owner.items()})
                       for j, t in enumerate(first["triggers"])]
    out["runs"] = history
    out["command"] = "; ".join(h.get("command", "") for h in history)
    return out


def reach_round(executed: np.ndarray, known: np.ndarray, target: float) -> np.ndarray:
    """Per curve (the last axis of `executed`: rounds 0..R), the first round whose utility is
    within `target` of `known` (broadcast over the other axes); R + 1 where none is."""
    hit = executed >= target * np.asarray(known)[..., None]
    return np.where(hit.any(axis=-1), hit.argmax(axis=-1), executed.shape[-1])


def best_known(per: list[dict[str, Any]]) -> np.ndarray:
    """Per trigger, the highest utility any method reached (held or executed), > 0."""
    known = np.array([max(max(r["best"][-1], max(r["executed"])) for r in t["runs"].values())
                      for t in per])
    return np.maximum(known, 1e-12)


def summarise(data: dict[str, Any]) -> dict[str, Any]:
    """Per method: mean best and executed utility over best known at each budget in AT;
    share of triggers reached; median rounds and messages to reach; NAC's paired
    differences against it (executed utility at 2, 5, 10 rounds; rounds and messages to
    reach), each with its 95% bootstrap interval."""
    per = data["triggers"]
    if not per:
        return {}
    rounds = data["rounds"]
    methods = list(per[0]["runs"])
    known = best_known(per)
    reach: dict[str, np.ndarray] = {}
    msgs: dict[str, np.ndarray] = {}
    ex: dict[str, np.ndarray] = {}
    for m in methods:
        e = np.array([t["runs"][m]["executed"] for t in per])  # (T, rounds + 1)
        mm = np.array([t["runs"][m]["messages"] for t in per])
        first = reach_round(e, known, data["target"])
        reach[m] = first.astype(float)
        msgs[m] = np.where(first <= rounds, mm[np.arange(len(per)), np.minimum(first, rounds)],
                           np.inf)
        ex[m] = e
    out: dict[str, Any] = {"best_known_mean": float(known.mean()), "methods": {}}
    for m in methods:
        b = np.array([t["runs"][m]["best"] for t in per])
        row: dict[str, Any] = {f"best@{r}": float(np.mean(b[:, r] / known))
                               for r in AT if r <= rounds}
        row |= {f"executed@{r}": float(np.mean(ex[m][:, r] / known)) for r in AT if r <= rounds}
        row["reached"] = float(np.mean(reach[m] <= rounds))
        row["rounds_to_reach_median"] = float(np.median(reach[m]))
        med = float(np.median(msgs[m]))
        row["messages_to_reach_median"] = med if np.isfinite(med) else None  # None: never
        if REFERENCE in methods and m != REFERENCE:
            for r in (2, 5, 10):
                if r <= rounds:
                    row[f"{REFERENCE}_minus_executed@{r}"] = bootstrap(
                        ex[REFERENCE][:, r] - ex[m][:, r])
            row[f"{REFERENCE}_minus_rounds_to_reach"] = bootstrap(
                reach[REFERENCE] - reach[m], np.median)
            finite = np.isfinite(msgs[REFERENCE]) & np.isfinite(msgs[m])
            row[f"{REFERENCE}_minus_messages_to_reach"] = bootstrap(
                msgs[REFERENCE][finite] - msgs[m][finite], np.median)
        out["methods"][m] = row
    return out


def write_accel(data: dict[str, Any], out_dir: Path) -> dict[str, Any]:
    summary = summarise(data)
    data["summary"] = summary
    rows, diffs = [], []
    at = [r for r in AT if r <= data["rounds"]]
    for m, v in summary.get("methods", {}).items():
        rows.append([m, *(f"{v[f'best@{r}']:.4f} / {v[f'executed@{r}']:.4f}" for r in at),
                     f"{v['reached']:.2f}", f"{v['rounds_to_reach_median']:.0f}",
                     "never" if v["messages_to_reach_median"] is None
                     else f"{v['messages_to_reach_median']:.0f}"])
        if f"{REFERENCE}_minus_rounds_to_reach" in v:
            diffs.append([m, *(format_ci(v[f"{REFERENCE}_minus_executed@{r}"], ".4f")
                               for r in (2, 5, 10) if r <= data["rounds"]),
                          format_ci(v[f"{REFERENCE}_minus_rounds_to_reach"], ".1f"),
                          format_ci(v[f"{REFERENCE}_minus_messages_to_reach"], ".0f")])
    n = len(data["triggers"])
    table = (f"{n} triggers; utility over the best known (best held / executed) after each "
             f"round budget; reached: within {data['target']} of the best known within "
             f"{data['rounds']} rounds (medians count a miss as {data['rounds'] + 1} rounds "
             f"and infinite messages)\n\n"
             + markdown_table(["method", *(f"r={r}" for r in at), "reached",
                               "rounds to reach", "messages to reach"], rows))
    if diffs:  # with the reference method among them
        table += (f"\n\n{REFERENCE} minus each, paired over the triggers, 95% bootstrap "
                  f"intervals (executed utility: mean; rounds and messages to reach: median)"
                  "\n\n" + markdown_table(["method", *(f"executed r={r}" for r in (2, 5, 10)
                                                     if r <= data["rounds"]),
                                             "rounds to reach", "messages to reach"], diffs))
    write_outputs("accel", data, table, out_dir, _plot(data))
    return data


def _plot(data: dict[str, Any]) -> Any:
    """Executed utility over the best known against rounds and against messages, mean over
    the triggers, and beside them what the curves cannot show apart: the reference method
    minus each, paired over the triggers, at 2, 5 and 10 rounds, with 95% bootstrap
    intervals (a point whose bar crosses zero is level with the reference)."""
    per = data["triggers"]
    plt = pyplot()
    fig, ax = plt.subplots(1, 3, figsize=(19, 4.6), gridspec_kw={"width_ratios": [1, 1, 1.2]})
    if not per:
        return fig
    known = best_known(per)
    methods = list(per[0]["runs"])
    for j, m in enumerate(methods):
        e = np.mean([np.asarray(t["runs"][m]["executed"]) / k for t, k in zip(per, known)],
                    axis=0)
        mm = np.mean([t["runs"][m]["messages"] for t in per], axis=0)
        style = {"color": method_colour(j), "label": m,
                 "linewidth": 2.2 if m == REFERENCE else 1.2}
        ax[0].plot(np.arange(len(e)), e, **style)
        # messages are positive from the first round on: round 0 (none sent) is left out
        ax[1].plot(mm[1:], e[1:], **style)
    ax[0].set(xlabel="communication round", ylabel="executed utility / best known",
              title=f"utility vs rounds ({len(per)} held-out triggers)")
    ax[1].set(xlabel="messages so far (mean, log)", ylabel="executed utility / best known",
              title="utility vs messages", xscale="log")
    summary = data.get("summary") or summarise(data)
    at = [r for r in (2, 5, 10) if r <= data["rounds"]]
    others = [m for m in methods if f"{REFERENCE}_minus_executed@{at[0]}" in
              summary["methods"].get(m, {})] if at else []
    for k, r in enumerate(at):
        mean, lo, hi = np.array([summary["methods"][m][f"{REFERENCE}_minus_executed@{r}"]
                                 for m in others]).T if others else (np.zeros(0),) * 3
        y = np.arange(len(others)) + (k - (len(at) - 1) / 2) * 0.25
        ax[2].errorbar(mean, y, xerr=[mean - lo, hi - mean], fmt="o", capsize=2,
                       label=f"after {r} rounds")
    ax[2].axvline(0.0, color="grey", linewidth=1)
    ax[2].set_yticks(np.arange(len(others)), others)
    ax[2].invert_yaxis()
    # linear within +-0.005 of zero, where most differences are, logarithmic beyond
    ax[2].set_xscale("symlog", linthresh=0.005)
    ax[2].set(xlabel=f"{REFERENCE} minus each: executed utility / best known (symlog)",
              title="paired differences, 95% bootstrap intervals")
    # below the panel: inside it, it hides the intervals of the last methods
    ax[2].legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=len(at))
    fig.legend(*ax[0].get_legend_handles_labels(), loc="center left",
               bbox_to_anchor=(1.0, 0.5), fontsize=8)
    fig.tight_layout()
    return fig


__all__ = ["METHODS", "ORACLES", "SEEDS", "best_known", "curves", "merge_accel", "reach_round",
           "run_accel", "run_method", "summarise", "triggers_of", "write_accel"]
