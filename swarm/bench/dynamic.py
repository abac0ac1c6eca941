"""`swarm bench dynamic` (10 seeds x 200 steps, paper Fig. 6) and `swarm bench novel`
(the four novel cases, paper Table I): whole episodes per algorithm, mean and std."""
from __future__ import annotations

import dataclasses
import gc
import os
import re
import time
from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from swarm.bench.harness import (
    bootstrap,
    cluster_facts,
    format_ci,
    machine,
    markdown_table,
    mean_std,
    merge_owners,
    method_colour,
    progress,
    pyplot,
    slanted_labels,
    source_digest,
    write_outputs,
)
from swarm.config import ScenarioCfg, load_scenario
from swarm.episode import run_episode
from swarm.errors import SwarmError

METRICS = ("score", "captures", "taken", "preserved", "utility", "messages", "coord_wall_s")
# The episode fields a clock measures (they differ run to run, and from machine to machine).
WALL_CLOCK = ("wall_s", "coord_wall_s")
NOVEL_CASES = ("case1", "case2", "case3", "case4")  # the paper's Table I
# the paper's Table I (overall utility, mean and std over 10 seeds; its utilities are not
# ours: compare the ranking and the ratios, not the values)
PAPER_NOVEL = {"greedy_ne": ((62, 19), (296, 38), (1161, 76), (198, 37)),
               "fast_max_sum": ((31, 14), (222, 33), (922, 93), (195, 26)),
               "hgan": ((63, 14), (282, 31), (990, 88), (206, 27)),
               "rl": ((70, 31), (256, 75), (972, 100), (196, 57)),
               "nac": ((74, 13), (316, 10), (1202, 50), (211, 17))}
CURVE_EVERY = 5  # steps between the points of an episode's curve
REFERENCE = "nac"  # the paired differences are this method minus each
PAIRED = ("utility", "captures", "score")
CLUSTER_EXTRA = '--scheduler needs the cluster extra: pip install -e ".[cluster]"'
CONNECT_TIMEOUT_S = 10.0  # to reach the scheduler
WORKER_WAIT_S = 60.0  # for a first worker to join it

# The code this process runs, taken when it imports this module: a Dask worker does when it
# first unpickles `_job`, and keeps that code until it restarts, whatever the files say later.
CODE = source_digest()

Job = tuple[ScenarioCfg, str, int, int, str | None]  # (case, algo, seed, steps, NAC model)
Episodes = dict[str, dict[str, list[dict[str, Any]]]]


def timeless(x: Any) -> Any:
    """`x` (episodes, summaries: nested dicts and lists) without the `WALL_CLOCK` fields:
    what must be equal between two runs of the same sweep, wherever they ran."""
    if isinstance(x, dict):
        return {k: timeless(v) for k, v in x.items() if k not in WALL_CLOCK}
    if isinstance(x, list):
        return [timeless(v) for v in x]
    return x


def _job(args: Job) -> dict[str, Any]:
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    cfg, algo, seed, steps, model = args
    ep = run_episode(cfg, algo, seed, steps=steps, model=model)
    return ep.as_dict() | {"curve": curve(ep.utility_trace, ep.capture_trace, ep.score_trace)}


def curve(utility: Sequence[float], captures: Sequence[int], score: Sequence[int],
          every: int = CURVE_EVERY) -> dict[str, list[Any]]:
    """An episode over time (the paper's Fig. 6), every `every` steps and at the last:
    the step count, the utility accumulated so far, the captures and the score so far."""
    n = len(utility)
    at = sorted({*range(every, n + 1, every), n} - {0})
    total = np.cumsum(np.asarray(utility, dtype=np.float64))
    return {"step": at, "utility": [float(total[s - 1]) for s in at],
            "captures": [int(captures[s - 1]) for s in at],
            "score": [int(score[s - 1]) for s in at]}


def run_episodes(cfgs: Sequence[ScenarioCfg], algos: Sequence[str], seeds: Sequence[int],
                 steps: int | None, jobs: int, scheduler: str | None = None,
                 cluster: dict[str, Any] | None = None, model: str | None = None) -> Episodes:
    """{scenario: {algo: [episode dicts by seed]}}, episodes spread over `jobs` local processes,
    or, given `scheduler` (a Dask address, tcp://HOST:8786), one task per (case, algo, seed) on
    that cluster's workers (`jobs` is then unused); `cluster`, if given, receives
    `cluster_facts` of the workers. The same episodes either way, but for `WALL_CLOCK`."""
    work = [(cfg, algo, seed, steps or cfg.world.steps, model)
            for cfg in cfgs for algo in algos for seed in seeds]
    bar = progress(len(work), "episodes")
    try:
        if scheduler:
            done = _on_cluster(work, scheduler, bar, cluster)
        elif jobs <= 1:
            done = list(_ticked(map(_job, work), bar))
        else:
            with ProcessPoolExecutor(max_workers=jobs) as pool:
                done = list(_ticked(pool.map(_job, work), bar))
    finally:
        if bar is not None:
            bar.close()
    out: Episodes = {}
    for (cfg, algo, _, _, _), ep in zip(work, done):
        out.setdefault(cfg.name, {}).setdefault(algo, []).append(ep)
    return out


def check_scheduler(address: str) -> None:
    """A malformed scheduler address is one line before any work (the run's reference
    episode, `machine`, takes seconds); whether it answers is for the connection to say."""
    try:
        from distributed.comm import parse_address, parse_host_port
    except ImportError:
        raise SwarmError(CLUSTER_EXTRA) from None
    try:
        scheme, where = parse_address(address)
        if scheme in ("tcp", "tls"):
            parse_host_port(where)
    except ValueError as e:
        raise SwarmError(f"bad Dask scheduler address {address!r}: {e}") from None


def _ticked(results: Iterable[dict[str, Any]], bar: Any) -> Iterable[dict[str, Any]]:
    for ep in results:
        if bar is not None:
            bar.update(1)
        yield ep


def _code() -> str:
    return CODE


def _on_cluster(work: list[Job], address: str, bar: Any,
                cluster: dict[str, Any] | None) -> list[dict[str, Any]]:
    """The episodes of `work`, in its order, run as Dask tasks by the scheduler at `address`."""
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise SwarmError(CLUSTER_EXTRA) from None
    failed = ""
    try:
        client = Client(address, timeout=f"{CONNECT_TIMEOUT_S}s", set_as_default=False)
    except ValueError as e:  # a malformed address
        failed = f"bad Dask scheduler address {address!r}: {e}"
    except OSError:  # refused, unknown host, no answer: distributed retries, then times out
        failed = (f"cannot reach the Dask scheduler at {address} within {CONNECT_TIMEOUT_S:g} s "
                  "(is `dask scheduler` running there, its port open?)")
    if failed:
        # The half-made Client sits in the error's traceback cycle; collected at exit, after
        # its event loop stopped, it would wait 2 x the timeout and print a traceback.
        gc.collect()
        raise SwarmError(failed)
    with client:
        try:
            client.wait_for_workers(1, timeout=WORKER_WAIT_S)
        except TimeoutError:
            raise SwarmError(f"no Dask worker joined the scheduler at {address} within "
                             f"{WORKER_WAIT_S:g} s (start `dask worker {address}` on the lab "
                             "machines)") from None
        try:
            done = _submit(client, as_completed, work, address, bar, cluster)
        except OSError as e:  # the scheduler went away mid-sweep
            raise SwarmError(f"lost the Dask scheduler at {address}: {e}") from None
        except Exception as e:
            # A worker without swarm (or an extra) fails to unpickle the task; `client.run`
            # brings that back as a bare Exception whose text names the module.
            missing = re.search(r"No module named '([^']+)'", str(e))
            if missing is None and not isinstance(e, ModuleNotFoundError):
                raise
            name = missing.group(1) if missing else getattr(e, "name", "?")
            raise SwarmError(f"a Dask worker cannot import {name}: install swarm there as here "
                             '(pip install -e ".[cluster]" and the extras this run needs), '
                             "then restart its worker") from None
    return done


def _submit(client: Any, as_completed: Any, work: list[Job], address: str, bar: Any,
            cluster: dict[str, Any] | None) -> list[dict[str, Any]]:
    """Check that every worker runs this checkout's code, then one task per episode."""
    codes: dict[str, str] = client.run(_code)
    other = sorted(w for w, c in codes.items() if c != CODE)
    if other:
        raise SwarmError(f"{len(other)} of {len(codes)} Dask workers ({other[0]}"
                         f"{', ...' if len(other) > 1 else ''}) run other swarm code than this "
                         f"checkout ({CODE}): update theirs and restart `dask worker` (it keeps "
                         "the code it first imported)")
    if cluster is not None:
        try:
            info = client.scheduler_info(n_workers=-1)
        except TypeError:  # distributed before the n_workers argument lists all workers
            info = client.scheduler_info()
        cluster.update(cluster_facts(address, dict(info), CODE))
    futures = [client.submit(_job, w, pure=False) for w in work]
    for _ in as_completed(futures, loop=client.loop):
        if bar is not None:
            bar.update(1)
    done: list[dict[str, Any]] = client.gather(futures)
    return done


def summarise(episodes: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for m in METRICS:
        mu, sd = mean_std([e[m] for e in episodes])
        out[m] = {"mean": mu, "std": sd}
    return out


def with_rounds(cfg: ScenarioCfg, rounds: int | None) -> ScenarioCfg:
    """`cfg` with `rounds` communication rounds per trigger (None: its own)."""
    if rounds is None:
        return cfg
    return dataclasses.replace(cfg, coordination=dataclasses.replace(cfg.coordination,
                                                                     rounds=rounds))


def run_dynamic(algos: Sequence[str], seeds: Sequence[int], steps: int | None, jobs: int,
                quick: bool = False, out_dir: Path = Path("results"),
                scheduler: str | None = None, model: str | None = None,
                rounds: int | None = None) -> dict[str, Any]:
    """The default scene's episodes of each method and seed; `rounds` overrides the rounds
    a trigger has (the round budget: where a better start matters)."""
    if scheduler:
        check_scheduler(scheduler)
    cfg = with_rounds(load_scenario("default"), rounds)
    if quick:
        cfg = cfg.scaled(24)
    cluster: dict[str, Any] = {}
    info, t0 = machine(quick), time.perf_counter()  # the code as it was when the run began
    eps = run_episodes([cfg], algos, seeds, steps, jobs, scheduler, cluster, model)[cfg.name]
    info["wall_s"] = time.perf_counter() - t0
    summary = {a: summarise(e) for a, e in eps.items()}
    data = {"kind": "dynamic", "machine": info, **_where(cluster),
            "scenario": cfg.name,
            "robots": {"swat": cfg.swat.count, "scout": cfg.scout.count,
                       "target": cfg.target.count},
            "seeds": list(seeds), "steps": steps or cfg.world.steps,
            "rounds": cfg.coordination.rounds, "summary": summary, "episodes": eps}
    write_dynamic(data, out_dir)
    return data


def write_dynamic(data: dict[str, Any], out_dir: Path) -> None:
    """dynamic.json, .md (the table) and .png (the bars) from a dynamic run's data (also
    after episodes of several runs were put together, each method's from one run)."""
    summary = data["summary"]
    base = summary.get("greedy_ne", {}).get("utility", {}).get("mean")
    rows = []
    for a, s in summary.items():
        rel = f"{100 * (s['utility']['mean'] / base - 1):+.1f}%" if base else "-"
        rows.append([a, _pm(s["utility"]), rel, _pm(s["score"]), _pm(s["captures"]),
                     _pm(s["taken"]), _pm(s["coord_wall_s"])])
    table = markdown_table(["algo", "utility (mean ± std)", "vs GreedyNE", "score", "captures",
                            "taken", "coordination s"], rows)
    paired = paired_differences(data["episodes"])
    data["paired"] = paired
    if paired:
        table += (f"\n\n{REFERENCE} minus each, paired by seed: mean and 95% bootstrap interval "
                  f"(seeds: where {REFERENCE} is higher / equal / lower)\n\n" + markdown_table(
                      ["algo", *PAIRED, "seeds by utility", "seeds by captures"],
                      [[a, *(format_ci(p[m]) for m in PAIRED),
                        *("/".join(map(str, p["wins"][m])) for m in ("utility", "captures"))]
                       for a, p in paired.items()]))
    write_outputs("dynamic", data, table, out_dir, _figure(data["episodes"], summary))


def paired_differences(episodes: dict[str, list[dict[str, Any]]],
                       reference: str = REFERENCE) -> dict[str, Any]:
    """`reference` minus each method, paired by seed, per metric in `PAIRED`: [mean, 95%
    bootstrap interval]; with the number of seeds where the reference is higher, equal, lower."""
    if reference not in episodes:
        return {}
    ref = {e["seed"]: e for e in episodes[reference]}
    out: dict[str, Any] = {}
    for algo, eps in episodes.items():
        both = [(ref[e["seed"]], e) for e in eps if algo != reference and e["seed"] in ref]
        if not both:
            continue
        row: dict[str, Any] = {"seeds": len(both), "wins": {}}
        for m in PAIRED:
            d = np.array([a[m] - b[m] for a, b in both], dtype=np.float64)
            row[m] = bootstrap(d)
            row["wins"][m] = [int(np.sum(d > 0)), int(np.sum(d == 0)), int(np.sum(d < 0))]
        out[algo] = row
    return out


def _figure(episodes: dict[str, list[dict[str, Any]]], summary: dict[str, Any]) -> Any:
    """The bars (utility and score per method), and beside them the episode over time (the
    paper's Fig. 6), mean over the seeds, where the episodes carry their curve: the utility
    accumulated so far (less GreedyNE's on the same seed, where GreedyNE was run, so that
    curves a few percent apart are told apart) and the captures so far."""
    curves = {a: {e["seed"]: e["curve"] for e in eps} for a, eps in episodes.items()
              if eps and all("curve" in e for e in eps)}
    if not curves:
        return _bars(summary, "dynamic scenes")
    plt = pyplot()
    fig, ax = plt.subplots(1, 4, figsize=(20, 4.5))
    _bar_axes(ax[:2], summary, "dynamic scenes")
    base = curves.get("greedy_ne")
    for j, (a, by_seed) in enumerate(curves.items()):
        steps = next(iter(by_seed.values()))["step"]
        seeds = [s for s, c in by_seed.items() if c["step"] == steps and
                 (base is None or (s in base and base[s]["step"] == steps))]
        if not seeds:
            continue
        u = np.array([by_seed[s]["utility"] for s in seeds])
        if base is not None:
            u = u - np.array([base[s]["utility"] for s in seeds])
        style = {"label": a, "lw": 2.2 if a == REFERENCE else 1.2,
                 "color": method_colour(j)}
        ax[2].plot(steps, u.mean(axis=0), **style)
        ax[3].plot(steps, np.mean([by_seed[s]["captures"] for s in seeds], axis=0), **style)
    ax[2].set(title="utility so far, mean over seeds" + (
        ", less GreedyNE's" if base is not None else ""), xlabel="step", ylabel="utility")
    ax[3].set(title="captures so far, mean over seeds", xlabel="step", ylabel="captures")
    # one legend for both curve panels, outside the data
    fig.legend(*ax[2].get_legend_handles_labels(), loc="center left",
               bbox_to_anchor=(1.0, 0.5), fontsize=8)
    fig.tight_layout()
    return fig

def run_novel(algos: Sequence[str], seeds: Sequence[int], steps: int | None, jobs: int,
              quick: bool = False, out_dir: Path = Path("results"),
              scheduler: str | None = None, model: str | None = None,
              names: Sequence[str] = NOVEL_CASES, rounds: int | None = None) -> dict[str, Any]:
    """The novel cases `names` (default all four); a part of them makes a partial table,
    which `merge_novel` completes with the other cases' runs. `rounds`: as `run_dynamic`."""
    if scheduler:
        check_scheduler(scheduler)
    cases = [with_rounds(load_scenario(name), rounds) for name in names]
    if quick:
        cases = [c.with_counts(max(4, c.swat.count // 10), 2, max(2, c.target.count // 10))
                 for c in cases]
    cluster: dict[str, Any] = {}
    info, t0 = machine(quick), time.perf_counter()
    eps = run_episodes(cases, algos, seeds, steps, jobs, scheduler, cluster, model)
    info["wall_s"] = time.perf_counter() - t0
    summary = {case: {a: summarise(e) for a, e in by_algo.items()} for case, by_algo in eps.items()}
    data = {"kind": "novel", "machine": info, **_where(cluster), "seeds": list(seeds),
            "steps": steps or cases[0].world.steps, "rounds": cases[0].coordination.rounds,
            "cases": {c.name: {"swat": c.swat.count, "scout": c.scout.count,
                               "target": c.target.count} for c in cases},
            "summary": summary, "episodes": eps}
    write_novel(data, out_dir)
    return data


def write_novel(data: dict[str, Any], out_dir: Path) -> None:
    """novel.json and .md from a novel run's data (also after runs of different cases were
    put together): the utility per case beside the paper's Table I, then score, captures,
    taken and coordination time per case, then `REFERENCE` minus each method per case."""
    summary, cases = data["summary"], data["cases"]
    names = [c for c in NOVEL_CASES if c in cases]
    algos = list(dict.fromkeys(a for c in names for a in summary[c]))
    header = ["algo"]
    for c in names:
        header += [f"{c} ({cases[c]['swat']} SWAT / {cases[c]['target']} TARGET)", "paper"]
    rows = []
    for a in algos:
        row = [a]
        for j, c in enumerate(names):
            s = summary[c].get(a)
            paper = PAPER_NOVEL.get(a)
            row += [_pm(s["utility"]) if s else "-",
                    f"{paper[int(c[-1]) - 1][0]} ± {paper[int(c[-1]) - 1][1]}" if paper else "-"]
        rows.append(row)
    detail = [[a, c, _pm(summary[c][a]["score"]), _pm(summary[c][a]["captures"]),
               _pm(summary[c][a]["taken"]), _pm(summary[c][a]["coord_wall_s"])]
              for c in names for a in algos if a in summary[c]]
    table = (markdown_table(header, rows) + "\n\n" +
             markdown_table(["algo", "case", "score", "captures", "taken", "coordination s"],
                            detail))
    paired = {c: paired_differences(data["episodes"][c]) for c in names}
    data["paired"] = {c: p for c, p in paired.items() if p}
    if data["paired"]:
        table += (f"\n\n{REFERENCE} minus each, paired by seed within each case: mean and 95% "
                  "bootstrap interval\n\n" + markdown_table(
                      ["algo", "case", *PAIRED],
                      [[a, c, *(format_ci(p[m]) for m in PAIRED)]
                       for c, by_algo in data["paired"].items() for a, p in by_algo.items()]))
    write_outputs("novel", data, table, out_dir)


def _where(cluster: dict[str, Any]) -> dict[str, Any]:
    """On a cluster, its workers' summary beside `machine` (which describes the head only)."""
    return {"cluster": cluster} if cluster else {}


def _pm(s: dict[str, float]) -> str:
    return f"{s['mean']:.1f} ± {s['std']:.1f}"


def _bars(summary: dict[str, Any], title: str) -> Any:
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    _bar_axes(ax, summary, title)
    fig.tight_layout()
    return fig


def _bar_axes(axes: Any, summary: dict[str, Any], title: str) -> None:
    """Utility and score per method: bars the mean over seeds, error bars one standard
    deviation over seeds (the spread of the episodes; the paired intervals are in the
    table), on two axes."""
    names = list(summary)
    for axis, metric in zip(axes, ("utility", "score")):
        axis.bar(names, [summary[a][metric]["mean"] for a in names],
                 yerr=[summary[a][metric]["std"] for a in names], capsize=4)
        axis.set(title=f"{metric}, {title}\nbar: mean, error bar: ±1 std over seeds",
                 ylabel=metric)
        slanted_labels(axis)


def merge_runs(runs: Sequence[dict[str, Any]], replace: bool = False) -> dict[str, Any]:
    """One dynamic or novel table from runs of the same kind, seeds and steps that hold
    different methods (or, for novel, different cases): each (case, method) must come from
    one run, unless `replace`, where a later run's (case, method) replaces an earlier
    run's. `runs` in the result lists each run's command and machine, and under `replaced`
    what of that run a later one replaced."""
    if not runs:
        raise SwarmError("nothing to merge")
    kind = runs[0]["kind"]
    for r in runs:
        if r["kind"] != kind or r["seeds"] != runs[0]["seeds"] or r["steps"] != runs[0]["steps"] \
                or r.get("rounds", 20) != runs[0].get("rounds", 20):
            raise SwarmError("runs to merge must be of one kind with the same seeds, steps and "
                             "rounds per trigger")
    if kind not in ("dynamic", "novel"):
        raise SwarmError(f"cannot merge {kind} runs")
    if kind == "dynamic" and any(r["scenario"] != runs[0]["scenario"] for r in runs):
        raise SwarmError("dynamic runs to merge must be of one scenario")
    out = dict(runs[0])
    out.pop("notes", None)  # a run's notes describe that run, not the merge

    def by_case(r: dict[str, Any]) -> dict[str | None, dict[str, Any]]:
        return {None: r["episodes"]} if kind == "dynamic" else r["episodes"]

    # (case, method) -> the run that gives it; case None for dynamic
    owner, history = merge_owners(
        runs, lambda r: [((case, algo), algo if case is None else f"{case}/{algo}")
                         for case, by_algo in by_case(r).items() for algo in by_algo],
        replace)
    cells = {key: by_case(runs[n])[key[0]][key[1]] for key, n in owner.items()}
    if kind == "dynamic":
        episodes = {algo: eps for (_, algo), eps in cells.items()}
        out["episodes"] = episodes
        out["summary"] = {a: summarise(e) for a, e in episodes.items()}
    else:
        novel: dict[str, dict[str, Any]] = {}
        for (case, algo), eps in cells.items():
            novel.setdefault(str(case), {})[algo] = eps
        cases: dict[str, Any] = {}
        for r in runs:
            cases.update(r["cases"])
        out["cases"], out["episodes"] = cases, novel
        out["summary"] = {c: {a: summarise(e) for a, e in by.items()} for c, by in novel.items()}
    out["runs"] = history
    out["command"] = "; ".join(h.get("command", "") for h in history)
    return out
