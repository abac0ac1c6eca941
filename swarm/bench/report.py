"""docs/results.md from the bench JSON files: each table with its command and machine."""
from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from swarm.bench.harness import seed_span
from swarm.bench.processors import reference_episode, stale_methods

TITLES = {"static": "Convergence on a fixed problem (paper Fig. 5)",
          "accel": "Acceleration on held-out triggers (paper Fig. 5, from the real start)",
          "accel_ablations": "NAC's chain budget and start: ablations on held-out triggers",
          "accel_khead": "The K head with the shipped model: NAC with and without it on held-out triggers",
          "accel_labels": "Which K label: the labels as a perfect K head on held-out triggers",
          "dynamic": "Long-term performance over dynamic scenes (paper Fig. 6)",
          "budget": "The round budget: NAC against each method as the rounds per trigger shrink",
          "novel": "Novel scenarios (paper Table I)",
          "kpays": "Where k pays: KS1, KS2, KS3 against the exact optimum",
          "nac": "NAC training: HGAN-K and HGAN-Init (paper Fig. 7)",
          "nac_eval": "NAC on its held-out episodes, by start, with the labels' shares",
          "nac_level": "NAC trained on the level Init label (not shipped)",
          "nac_level_eval": "NAC's Init top-1 against the best and the level Init labels",
          "accel_level": "Acceleration: NAC with the level-label model against the shipped one",
          "nac_labels": "How determined NAC's Init label is: two KS4 solves of each trigger",
          "rl": "RL training: the shared policy's reward (paper Fig. 7, right)",
          "bench_nac": "NAC at a trigger: what one agent pays",
          "bench_ks_coal": "KS-COAL to convergence on the default snapshot",
          "bench_world": "Cost of a simulated step and of a utility evaluation",
          "determinism": "One answer on every processor (docs/determinism.md)",
          "bench_up": "swarm up at 170 robots",
          "up_series": "swarm up at 170 robots, realtime: methods x seeds against swarm sim",
          "up_series_2": "swarm up at 170 robots, realtime: KS2 with a late robot keeping its last command",
          "up_series_3": "swarm up at 170 robots, realtime: KS2 at b589df8 (cheaper agents)",
          "up_series_3_2239c81": "swarm up at 170 robots, realtime: KS2 at 2239c81, interleaved with up_series_3",
          "up_series_4": "swarm up at 170 robots, realtime: KS2 anytime and holding, NAC and GreedyNE at 5a56c50",
          "viewer_lag": "The live viewer's lag at 170 robots (gRPC client)",
          "viewer_lag_browser": "The live viewer's lag at 170 robots in Chromium (software GL)",
          "scaling": "The cost of a swarm up step against the team's size",
          "bench_transport": "The lockstep protocol alone"}


# a run without a reference episode ran the processor-dependent numerics of its time
STALE = ("**Stale:** this run carries no reference episode of each method (ks2, nac, "
         "greedy_ne), so it was made by older code: its figures may not be reproduced at "
         "HEAD. Run it again.")
STALE_FOR = ("**Stale for {0}:** the reference episode of {0} that this run carries differs "
             "from the code's now (a change to the method, or to its model), so its figures "
             "of {0} are of other code. Run it again.")
_NOW: dict[bool, dict[str, Any]] = {}


def _now(quick: bool) -> dict[str, Any]:
    """This code's reference episodes (full size, or `quick`), computed once."""
    if quick not in _NOW:
        _NOW[quick] = reference_episode(quick)
    return _NOW[quick]


COMMANDS = {"bench_ks_coal": "python benchmarks/bench_ks_coal.py --ks 1,2,3,4 --timeout 300",
            "bench_nac": "python benchmarks/bench_nac.py --repeats 200 --out docs/results/bench_nac.json",
            "bench_world": "python benchmarks/bench_world.py",
            "determinism": "python benchmarks/check_determinism.py"}


def _machine(m: dict[str, Any] | str) -> str:
    if isinstance(m, str):  # older files: a line of text
        return m
    cpus = m.get("cpus", m.get("cpu_count", "?"))
    return (f"{m.get('cpu', m.get('platform', '?'))}, {cpus} CPUs, Python "
            f"{m.get('python', '?')}, numpy {m.get('numpy', '?')}"
            + (f", {m['when']}" if "when" in m else "")
            + (f", commit {m['commit']}" if "commit" in m else "")
            + (f", load {m['loadavg']}" if "loadavg" in m else ""))


def _ks_table(data: dict[str, Any]) -> str:
    from swarm.bench.harness import markdown_table

    rows = [[r["algo"], r["k"] if r["k"] is not None else "-", r.get("rounds", "-"),
             r.get("converged", "-"), round(r.get("wall_s", float("nan")), 3),
             r.get("utility", "-"), r.get("messages", "-"), r.get("packets", "-"),
             r.get("status", "")] for r in data["runs"]]
    head = ["algo", "k", "rounds", "converged", "wall s", "utility", "messages", "packets",
            "status"]
    return f"Problem: {data.get('source', '')}, {data.get('problem', {})}\n\n" + \
        markdown_table(head, rows)


def _world_table(data: dict[str, Any]) -> str:
    from swarm.bench.harness import markdown_table

    rows = []
    for section in ("state", "episode", "utility"):
        for name, r in data.get(section, {}).items():
            if isinstance(r, dict) and "median_s" in r:
                rows.append([section, name, r["n"], f"{1e6 * r['median_s']:.1f}",
                             f"{1e6 * r['p90_s']:.1f}"])
    return markdown_table(["section", "what", "n", "median us", "p90 us"], rows)


def _nac_table(data: dict[str, Any]) -> str:
    from swarm.bench.harness import markdown_table

    d, t = data["data"], data["training"]
    rows = [[split, m["samples"], m["robots"], f"{m['k_accuracy']:.3f}", f"{m['k_mse']:.3f}",
             ", ".join(f"{k}: {'-' if v is None else f'{v:.2f}'}"
                       for k, v in m["k_accuracy_by_level"].items()),
             f"{m['init_top1']:.3f}"] for split, m in data["metrics"].items()]
    rows += [[f"validation, {name}", m["samples"], m["robots"], f"{m['k_accuracy']:.3f}",
              f"{m['k_mse']:.3f}", ", ".join(f"{k}: {'-' if v is None else f'{v:.2f}'}"
                                            for k, v in m["k_accuracy_by_level"].items()),
              f"{m['init_top1']:.3f}"]
             for name, m in data.get("validation_by_scenario", {}).items()]
    folders = d.get("folders", [d])
    head = ("Data: " + "; ".join(
        f"{f['scenario']} ({f.get('steps') or 'all'} steps), training seeds "
        f"{seed_span(f['train_seeds'])}, validation seeds {seed_span(f['val_seeds'])} "
        f"(`{f.get('data_command', '')}`)" for f in folders) + ". Training: "
            f"{t['epochs_run']} epochs, best {t['best_epoch']}, {t['wall_s']:.0f} s on "
            f"{t['threads']} threads; hidden {t['hidden']}, {t['heads']} heads; feature "
            f"fingerprint {data['fingerprint']}.")
    tuned = data.get("tuning")
    if tuned:
        t2, t3 = tuned["k_thresholds"]
        head += (f" K label: {d.get('k_label', '?')}; thresholds picked on {tuned['triggers']} "
                 f"triggers of seeds {tuned['seeds']}: k = 2 from {t2:.3f}"
                 + (f", k = 3 from {t3:.3f}" if tuned["shares"][1] > 0 else ", never 3")
                 + f" ({100 * tuned['shares'][0]:.0f}% of the robots at k >= 2 there).")
    head += "\n\n"
    return head + markdown_table(["split", "graphs", "robots", "K accuracy", "K MSE",
                                  "K accuracy by k*", "Init top-1"], rows)


def _rl_table(data: dict[str, Any]) -> str:
    """The RL training run: its configuration, then the first and last episodes' means."""
    from swarm.bench.harness import markdown_table

    c, curve = data["config"], data["curve"]
    n = max(1, min(20, len(curve) // 5))
    rows = []
    for label, part in ((f"first {n}", curve[:n]), (f"last {n}", curve[-n:])):
        rows.append([label, f"{sum(e['reward'] for e in part) / len(part):.1f}",
                     f"{sum(e['utility'] for e in part) / len(part):.1f}",
                     f"{sum(e['score'] for e in part) / len(part):.1f}"])
    head = (f"PPO, one actor-critic shared by all defenders (docs/rl.md): {len(curve)} "
            f"episodes of the {data['scenario']} scene (seeds {curve[0]['seed']}.."
            f"{curve[-1]['seed']}), {c['jobs']} rollout processes, hidden {c['hidden']}, lr "
            f"{c['lr']}, individual weight {data['individual']:g}; {data['wall_s'] / 60:.1f} "
            f"min; observation fingerprint {data['fingerprint']}.\n\n")
    return head + markdown_table(["episodes", "reward (per robot)", "team utility", "score"],
                                 rows)


def _nac_cost_table(data: dict[str, Any]) -> str:
    from swarm.bench.harness import markdown_table

    def ms(r: dict[str, Any], k: str) -> str:
        return f"{1e3 * r[k]['median_s']:.2f} / {1e3 * r[k]['p90_s']:.2f}"

    # `init` (HGAN-Init alone, what NAC runs) is absent from runs made before NAC dropped
    # its K head, whose `plan` ran both branches
    rows = [[f"{r['seed']}:{r['step']}", r["robots"], r["tasks"], r["edges"], ms(r, "graph"),
             ms(r, "init") if "init" in r else "-", ms(r, "forward"), ms(r, "plan")]
            for r in data["snapshots"]]
    return markdown_table(["snapshot (seed:step)", "robots", "tasks", "edges",
                           "features ms (median / p90)", "HGAN-Init ms", "both branches ms",
                           "plan ms"], rows)


def _determinism_table(data: dict[str, Any]) -> str:
    from swarm.bench.harness import markdown_table

    settings = list(data.get("settings", {}))
    groups: dict[tuple[str, int], dict[str, Any]] = {}
    for r in data.get("runs", []):
        groups.setdefault((r["algo"], r["seed"]), {})[r["setting"]] = r["figures"]
    rows = []
    for (algo, seed), by in groups.items():
        ref = by.get(settings[0], {}) if settings else {}
        same = sum(by.get(e) == ref for e in settings)
        rows.append([algo, seed, ref.get("captures", "-"), repr(ref.get("utility", "-")),
                     ref.get("triggers", "-"), f"{same}/{len(settings)}"])
    head = (f"{data.get('steps', '?')} steps; settings: "
            + "; ".join(f"{e} ({' '.join(f'{k}={v}' for k, v in env.items()) or 'as it is'})"
                        for e, env in data.get("settings", {}).items())
            + f". Identical everywhere: {'yes' if data.get('identical') else 'NO'}.\n\n")
    return head + markdown_table(["algo", "seed", "captures", "utility", "triggers",
                                  "settings with the same figures"], rows)


def _runs(results: Path, name: str) -> list[tuple[str, dict[str, Any]]]:
    """(file stem, data) of `name`.json and its variants `name`_*.json."""
    files = [results / f"{name}.json", *sorted(results.glob(f"{name}_*.json"))]
    return [(f.stem, json.loads(f.read_text())) for f in files if f.is_file()]


def _up_table(results: Path) -> str:
    """`benchmarks/bench_up.py`'s runs, one row each (lockstep, realtime, other seeds)."""
    from swarm.bench.harness import markdown_table

    rows = []
    for stem, d in _runs(results, "bench_up"):
        same = d.get("equals_sim")
        share = d.get("utility_vs_lockstep")
        rows.append([stem, d.get("clock"), d.get("seed"), d.get("robots"), d.get("steps"),
                     f"{d['steps_per_s']:.2f}", d.get("live_after_s"),
                     f"{d['peak_pss_bytes'] / 1024 ** 3:.2f}", f"{d['agent_cpu_s']:.0f}",
                     f"{d['utility']:.2f}",
                     "-" if same is None else ("yes" if same else "NO"),
                     "-" if share is None else f"{share:.3f}",
                     _machine(d.get("machine", "?"))])
    return markdown_table(["file", "clock", "seed", "robots", "steps", "steps/s",
                           "all live after s", "peak PSS GiB", "agent CPU s", "utility",
                           "equals swarm sim", "utility / lockstep's", "machine"], rows)


def _transport_table(results: Path) -> str:
    """`benchmarks/bench_transport.py`'s runs: the lockstep rounds of one episode replayed
    over Zenoh by processes that do no coalition work."""
    from swarm.bench.harness import markdown_table

    rows = [[stem, d.get("sync", "clock"), "yes" if d.get("radio_callbacks") else "no",
             d.get("agents"), d.get("rounds"), f"{d['rounds_per_s']:.1f}",
             f"{d['steps_per_s_allowed']:.2f}", f"{d['robot_processes_cpu_s']:.0f}",
             d.get("packets_heard"), d.get("dropped_out_of_range")]
            for stem, d in _runs(results, "bench_transport")]
    return markdown_table(["file", "rounds called by", "radio callbacks", "agents", "rounds",
                           "rounds/s", "steps/s it allows",
                           "robot processes' CPU s", "packets heard",
                           "radio deliveries dropped out of range"], rows)


def _scaling_table(data: dict[str, Any]) -> str:
    """`benchmarks/bench_scaling.py`: one row per (density, robots), then the fitted
    exponents."""
    from swarm.bench.harness import markdown_table

    rows = [[p["density"], p["robots"], f"{p['steps_per_s']:.2f}",
             f"{p['wall_per_step_s']:.2f}", f"{p['agent_cpu_per_step_s']:.2f}",
             f"{p['deliveries_per_step']:.0f}", f"{p['peak_pss_bytes'] / 1024 ** 3:.2f}",
             "yes" if p["equals_sim"] else "NO"] for p in data["points"]]
    fits = "; ".join(f"{d}: wall per step ~ N^{f['exponent']:.2f}, agent CPU per step ~ "
                     f"N^{f['cpu_exponent']:.2f}" for d, f in data["fits"].items())
    return markdown_table(["density", "robots", "steps/s", "wall s a step",
                           "agent CPU s a step", "radio deliveries a step", "peak PSS GiB",
                           "equals swarm sim"], rows) + f"\n\nLeast-squares fits: {fits}."


def _nac_eval_table(data: dict[str, Any]) -> str:
    """`swarm nac eval --held-out -o`: a row per folder and start."""
    from swarm.bench.harness import markdown_table

    rows = []
    for f in data["folders"]:
        for start, m in f["by_start"].items():
            lab = f["labels"][start]
            rows.append([f.get("scenario"), seed_span(f["seeds"]), start, m["samples"],
                         m["robots"], f"{m['init_top1']:.3f}", f"{m['k_accuracy']:.3f}",
                         " / ".join(f"{100 * v:.1f}%" for v in lab["k_shares"].values()),
                         f"{100 * lab['idle']:.1f}%"])
    return f"Model fingerprint {data.get('fingerprint')}.\n\n" + markdown_table(
        ["scenario", "seeds", "start", "graphs", "robots", "Init top-1", "K accuracy",
         "k* = 1 / 2 / 3", "idle in nu*"], rows)


def _labels_table(data: dict[str, Any]) -> str:
    """`benchmarks/nac_label_agreement.py`: how often two KS4 solves of a trigger agree."""
    from swarm.bench.harness import markdown_table

    s = data["summary"]

    def ci(v: list[float] | None) -> str:
        return "-" if v is None else f"{v[0]:.3f} [{v[1]:.3f}, {v[2]:.3f}]"

    return markdown_table(
        ["seeds", "triggers", "robots agreeing", f"triggers within {data['level']:.1%}",
         "robots agreeing there", "real start's solve the best", "robots it keeps"],
        [[seed_span(data["seeds"]), s["triggers"], ci(s["agree"]), s["level_triggers"],
          ci(s["agree_when_level"]), f"{100 * s['real_start_best_share']:.1f}%",
          f"{100 * s['stay']:.1f}%"]])


def _init_labels_table(data: dict[str, Any]) -> str:
    """Init top-1 of each model against each Init label, by start."""
    from swarm.bench.harness import markdown_table

    rows = [[key.replace("_model_vs_", " model, ").replace("_label", " label"),
             f"{v['previous']:.3f}", f"{v['idle']:.3f}", f"{v['all']:.3f}"]
            for key, v in data["init_top1"].items()]
    return markdown_table(["model, label", "real start", "all idle", "both"], rows)


def _browser_lag_table(data: dict[str, Any]) -> str:
    """`benchmarks/viewer_lag_browser.py`: how far the browser's viewer was behind."""
    from swarm.bench.harness import markdown_table

    mean = data.get("behind_mean")
    return markdown_table(
        ["robots", "steps", "clock", "grabs", "read", "steps behind, most", "steps behind, mean"],
        [[data.get("robots"), data.get("steps"), data.get("clock"), data.get("grabs"),
          data.get("read"), data.get("behind_max"), "-" if mean is None else f"{mean:.2f}"]])


# results file -> its table, for the files without a .md of their own
TABLES: dict[str, Callable[[dict[str, Any]], str]] = {
    "bench_ks_coal": _ks_table, "bench_world": _world_table, "nac": _nac_table,
    "rl": _rl_table, "bench_nac": _nac_cost_table, "determinism": _determinism_table,
    "scaling": _scaling_table, "nac_eval": _nac_eval_table, "nac_labels": _labels_table,
    "viewer_lag_browser": _browser_lag_table, "nac_level": _nac_table,
    "nac_level_eval": _init_labels_table}
FAMILY_TABLES: dict[str, Callable[[Path], str]] = {"bench_up": _up_table,
                                                   "bench_transport": _transport_table}


def build_report(results: Path, out: Path) -> Path:
    """Write `out` (markdown) from results/<name>.json + .md (+ .png) for each bench run."""
    parts = ["# Results", "",
             ("Generated by `swarm bench report` from the files in "
              f"`{results}`; every section names the command that produced it and the machine.")]
    for name, title in TITLES.items():
        js = results / f"{name}.json"
        if not js.exists():
            continue
        data = json.loads(js.read_text())
        command = data.get("command", data.get("training", {}).get(
            "command", COMMANDS.get(name, "(not recorded)")))
        parts += ["", f"## {title}", "",
                  f"Command: `{command}`  ",
                  f"Machine: {_machine(data.get('machine', {}))}", ""]
        m = data.get("machine", {})
        ref = m.get("reference") if isinstance(m, dict) else None
        stale = None if not isinstance(ref, dict) else stale_methods(ref, _now("robots" in ref))
        if stale is None:
            parts += [STALE, ""]
        elif stale:
            parts += [STALE_FOR.format(", ".join(stale)), ""]
        md = results / f"{name}.md"
        if md.exists():
            parts.append(md.read_text().rstrip())
        elif name in TABLES:
            parts.append(TABLES[name](data))
        elif name in FAMILY_TABLES:  # a file and its variants (name_*.json), one row each
            parts.append(FAMILY_TABLES[name](results))
        png = results / f"{name}.png"
        if png.exists():
            rel = png.relative_to(out.parent) if png.is_relative_to(out.parent) else png
            parts += ["", f"![{name}]({rel})"]
        if data.get("notes"):
            parts += ["", data["notes"]]
    out.write_text("\n".join(parts) + "\n")
    return out
