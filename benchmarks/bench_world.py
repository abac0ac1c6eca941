"""Cost of one simulation step and of the task utilities, on the default scenario.

    .venv/bin/python benchmarks/bench_world.py [--quick] [--out results/bench_world.json]

(a) The pieces of one episode step, measured two ways:
    - `state`: repeated from one fixed state (step --step of seed --seed, the defenders
      driving to the goals of their real motion strategies): `World.step` and
      `Knowledge.update` each run on a fresh deep copy, so every repeat does the same work;
    - `episode`: once per step over a whole episode (first steps skipped as warm-up), so
      the spread includes the GMM refits of `Knowledge.update` (every 5 steps at most).
(b) One utility evaluation f_m(C) per task kind on coalitions of the snapshot problem
    (`snapshot_problem`): the kind's largest actual coalition, or 4 capable robots when
    the snapshot leaves it empty; and the team utility rho (eq. 2) of the snapshot's
    initial assignment, with a cold and with a warm coalition cache.

Times are wall-clock (`time.perf_counter`), in seconds in the JSON, milliseconds or
microseconds in the table. A benchmark prints figures; it asserts nothing about time.
"""
from __future__ import annotations

import argparse
import copy
import json
import os
import sys
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from swarm.config import ScenarioCfg, load_scenario
from swarm.episode import PHASES, Episode, InProcess, commands, snapshot_problem
from swarm.errors import SwarmError
from swarm.model.problem import IDLE, CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.tasks.build import problem_from_view
from swarm.tasks.kinds import task_ref

RESULTS = Path(__file__).resolve().parents[1] / "results"
KINDS = ("explore", "capture", "defend")
CAPABLE_COALITION = 4  # members of a coalition drawn from capable robots
WARMUP = 3  # untimed calls before each measured series


def machine_info() -> dict[str, Any]:
    """Where the figures come from (`swarm.bench.harness.machine`: platform, CPUs, the
    libraries, the commit, the reference episode), with the CPUs usable and the load."""
    from swarm.bench.harness import machine

    info = machine()
    if hasattr(os, "sched_getaffinity"):
        info["cpus_usable"] = len(os.sched_getaffinity(0))
    if hasattr(os, "getloadavg"):
        info["loadavg"] = [round(x, 2) for x in os.getloadavg()]
    return info


def stats(samples: list[float], per: int = 1) -> dict[str, Any]:
    """Median, p90, mean and min of samples (seconds), each divided by `per` calls."""
    a = np.asarray(samples, dtype=float) / per
    return {"n": len(a), "median_s": float(np.median(a)), "p90_s": float(np.percentile(a, 90)),
            "mean_s": float(a.mean()), "min_s": float(a.min())}


def timed(fn: Callable[[], object], repeats: int, setup: Callable[[], object] | None = None,
          inner: int = 1) -> dict[str, Any]:
    """Stats of `repeats` timings of `inner` calls of fn; setup() runs untimed before each."""
    samples = []
    for r in range(WARMUP + repeats):
        if setup is not None:
            setup()
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        if r >= WARMUP:
            samples.append(time.perf_counter() - t0)
    return stats(samples, inner)


def write_json(data: dict[str, Any], out: Path) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(data, indent=2) + "\n")


# ---- (a) the simulation step -----------------------------------------------------------

def bench_state(cfg: ScenarioCfg, seed: int, step: int, algo: str,
                repeats: int) -> tuple[dict[str, Any], CoalitionProblem]:
    """Each piece of step `step`, repeated from that step's fixed state."""
    ep = Episode(cfg, seed, InProcess(cfg, algo, seed), algo=algo)
    for _ in range(step):
        ep.step()
    world0, kn0, previous = copy.deepcopy(ep.world), copy.deepcopy(ep.knowledge), ep.tasks_by_id
    obs = ep.world.observe()
    ep.step()
    view, problem, assign = ep.view, ep.problem, ep.assignment
    assert view is not None and problem is not None and assign is not None
    cmd = commands(view, problem, assign, cfg)
    box: dict[str, Any] = {}

    def fresh_world() -> None:
        box["w"] = copy.deepcopy(world0)

    def fresh_knowledge() -> None:
        box["k"] = copy.deepcopy(kn0)

    out = {
        "World.observe": timed(world0.observe, repeats),
        "Knowledge.update": timed(lambda: box["k"].update(obs), repeats, fresh_knowledge),
        "Knowledge.view": timed(ep.knowledge.view, repeats),
        "problem_from_view": timed(lambda: problem_from_view(view, cfg, previous), repeats),
        "motion commands": timed(lambda: commands(view, problem, assign, cfg), repeats),
        "World.step": timed(lambda: box["w"].step(cmd), repeats, fresh_world),
    }
    probe = copy.deepcopy(kn0)
    before = probe.means
    probe.update(obs)
    refit = probe.means is not before  # a refit replaces the estimate's arrays
    out["_state"] = {"step": step, "tasks": problem.n_tasks, "robots": problem.n_robots,
                     "moving": int(np.count_nonzero(cmd[:, 0])), "gmm_refit_in_update": refit}
    return out, problem


def bench_episode(cfg: ScenarioCfg, seed: int, steps: int, algo: str,
                  warmup: int) -> dict[str, Any]:
    """Each piece timed once per step over an episode of `steps` steps (the step loop's
    own phase timings, `Episode(phases=...)`)."""
    phases: dict[str, list[float]] = {}
    ep = Episode(cfg, seed, InProcess(cfg, algo, seed), algo=algo, steps=steps, phases=phases)
    triggered = []
    for _ in range(steps):
        before = ep.result.triggers
        ep.step()
        triggered.append(ep.result.triggers > before)
    out = {}
    for name in PHASES:
        samples = phases[name][warmup:]
        if name == "coordination":
            flags = triggered[warmup:]
            out["coordination (triggers)"] = stats([t for t, f in zip(samples, flags) if f])
            out["no trigger (carry)"] = stats([t for t, f in zip(samples, flags) if not f])
        else:
            out[name] = stats(samples)
    return out


# ---- (b) utilities -----------------------------------------------------------------------

def pick_coalition(problem: CoalitionProblem, kind: str) -> tuple[int, np.ndarray, str] | None:
    """(task index, members, source) for one task of `kind`: its largest actual coalition in
    the problem's initial assignment (one of positive value if any), else the first CAPABLE_COALITION capable robots of
    the kind's task with the most capable robots."""
    idx = [m for m, t in enumerate(problem.tasks) if task_ref(t.id)[0] == kind]
    if not idx:
        return None
    init = problem.initial
    sizes = {m: int(np.count_nonzero(init == m)) for m in idx}
    worth = {m: problem.tasks[m].utility.value(np.flatnonzero(init == m)) > 0.0 for m in idx}
    best = max(idx, key=lambda m: (sizes[m] > 0, worth[m], sizes[m], -m))
    if sizes[best] > 0:
        return best, np.flatnonzero(init == best).astype(np.int64), "actual"
    capable = {m: [i for i, r in enumerate(problem.robots) if m in r.tasks] for m in idx}
    best = max(idx, key=lambda m: (len(capable[m]), -m))
    return best, np.asarray(capable[best][:CAPABLE_COALITION], dtype=np.int64), "capable"


def bench_utilities(problem: CoalitionProblem, repeats: int, inner: int) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for kind in KINDS:
        pick = pick_coalition(problem, kind)
        if pick is None:
            out[kind] = {"skipped": "no task of this kind in the snapshot"}
            continue
        m, members, source = pick
        u = problem.tasks[m].utility
        res = timed(partial(u.value, members), repeats, inner=inner)
        res.update({"task_id": problem.tasks[m].id, "coalition": len(members),
                    "source": source, "value": float(u.value(members))})
        out[kind] = res
    assign = problem.initial
    box: dict[str, TeamUtility] = {}

    def cold() -> None:
        box["t"] = TeamUtility(problem)

    rho_cold = timed(lambda: box["t"].rho(assign), repeats, cold)
    warm = TeamUtility(problem)
    rho_warm = timed(lambda: warm.rho(assign), repeats, inner=max(1, inner // 10))
    assigned = int(np.count_nonzero(assign != IDLE))
    for r in (rho_cold, rho_warm):
        r.update({"value": warm.rho(assign), "tasks": problem.n_tasks, "assigned": assigned})
    out["rho (cold cache)"], out["rho (warm cache)"] = rho_cold, rho_warm
    return out


# ---- the program ---------------------------------------------------------------------------

def _fmt(s: float) -> str:
    return f"{s * 1e3:9.3f} ms" if s >= 1e-3 else f"{s * 1e6:9.2f} us"


def print_table(title: str, rows: dict[str, Any], note: Callable[[str, Any], str]) -> None:
    print(title)
    print(f"  {'what':<24} {'n':>5} {'median':>12} {'p90':>12}  note")
    for name, r in rows.items():
        if name.startswith("_"):
            continue
        if "skipped" in r:
            print(f"  {name:<24} {'-':>5} {'-':>12} {'-':>12}  {r['skipped']}")
            continue
        print(f"  {name:<24} {r['n']:>5} {_fmt(r['median_s']):>12} {_fmt(r['p90_s']):>12}"
              f"  {note(name, r)}")


def _utility_note(name: str, r: dict[str, Any]) -> str:
    if name.startswith("rho"):
        return f"{r['tasks']} tasks, {r['assigned']} robots assigned, rho {r['value']:.4f}"
    return f"task {r['task_id']}, |C| = {r['coalition']} ({r['source']}), f = {r['value']:.4f}"


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="default")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--step", type=int, default=50, help="the fixed state and the snapshot")
    p.add_argument("--algo", default="greedy_ne", help="how the defenders coordinate")
    p.add_argument("--repeats", type=int, default=None, help="default 50 (--quick: 30)")
    p.add_argument("--episode-steps", type=int, default=None,
                   help="steps of the timed episode (default: the scenario's; --quick: 40)")
    p.add_argument("--quick", action="store_true", help="fewer repeats and a shorter episode")
    p.add_argument("--out", type=Path, default=RESULTS / "bench_world.json")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        cfg = load_scenario(args.scenario)
    except SwarmError as e:
        print(f"bench_world: error: {e}", file=sys.stderr)
        return 2
    if not 0 <= args.step < cfg.world.steps:
        print(f"bench_world: error: --step {args.step} is outside the episode "
              f"(0..{cfg.world.steps - 1})", file=sys.stderr)
        return 2
    repeats = args.repeats or (30 if args.quick else 50)
    inner = 200 if args.quick else 1000
    ep_steps = args.episode_steps or (40 if args.quick else cfg.world.steps)
    warmup = min(5, ep_steps // 4)
    machine = machine_info()
    state, driven = bench_state(cfg, args.seed, args.step, args.algo, repeats)
    episode = bench_episode(cfg, args.seed, ep_steps, args.algo, warmup)
    problem = snapshot_problem(cfg, args.seed, args.step, algo=args.algo)
    same = ([t.id for t in problem.tasks] == [t.id for t in driven.tasks]
            and np.array_equal(problem.initial, driven.initial))
    utilities = bench_utilities(problem, repeats, inner)
    st = state["_state"]
    print(f"{cfg.name}: {cfg.swat.count} SWAT, {cfg.scout.count} SCOUT, {cfg.target.count} "
          f"TARGET; seed {args.seed}, coordination by {args.algo}")
    print(f"machine: {machine.get('cpu', machine['platform'])}, {machine['cpus']} CPUs, python "
          f"{machine['python']}, numpy {machine['numpy']}, load {machine.get('loadavg')}")
    print_table(f"(a) step {st['step']} repeated from its state ({repeats} repeats; "
                f"{st['robots']} defenders, {st['moving']} moving, {st['tasks']} tasks; "
                f"GMM refit in update: {st['gmm_refit_in_update']})",
                state, lambda n, r: "")
    print_table(f"(a) once per step over a {ep_steps}-step episode (first {warmup} skipped)",
                episode, lambda n, r: f"mean {_fmt(r['mean_s']).strip()}")
    print_table(f"(b) utility evaluations on the step-{args.step} snapshot "
                f"({repeats} x {inner} calls; rho: {repeats} x 1 cold, "
                f"{repeats} x {max(1, inner // 10)} warm)", utilities, _utility_note)
    if not same:
        print("note: the repeated state's problem differs from snapshot_problem at this step")
    write_json({"bench": "world", "scenario": cfg.name, "seed": args.seed, "step": args.step,
                "algo": args.algo, "repeats": repeats, "inner": inner,
                "machine": machine, "state": state, "episode_steps": ep_steps,
                "episode_warmup": warmup, "episode": episode, "utility": utilities,
                "driver_matches_snapshot": bool(same)}, args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
