"""`swarm up --robots 170 --steps 50 --clock lockstep` (or realtime) on this machine, measured.

Prints and writes (docs/results/bench_up.json): time until every agent is live, total
proportional (PSS) and resident (RSS) memory of every process of the run, sampled every
`PSS_EVERY` seconds (peak), packet latency p50/p99 (from the sender's send time to the
agent's radio taking the packet in, from the agents' own records: its arrival in realtime,
where each packet wakes the agent; in lockstep, where the radio is read when the clock
calls a round, the time it is read: swarm.transport.zenoh), simulated steps per wall
second, dropped and late packets, and the agents' CPU time. The run is its own process
group, killed at the end.

    python benchmarks/bench_up.py [--robots 170] [--steps 50] [--seed 0]
        [--clock lockstep|realtime] [--between anytime|hold] [--defender-nice N] [-o FILE]

With `--clock realtime` it also reports the agents' rounds per trigger, the rounds started on
their wait's timeout, the views skipped as overtaken, and the accumulated utility against
the lockstep run's with the same seed and steps (computed in-process by `swarm sim`'s
loop, which the lockstep run equals: tests/integration/test_swarm_up.py); the default
output is then docs/results/bench_up_realtime.json.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import re
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from swarm.bench.harness import machine
from swarm.config import BETWEEN, DENSITIES

# Reading /proc/<pid>/smaps_rollup walks every page table of 175 processes: sampled once a
# second, that walk was 6% of the machine's CPU during the run it measures (perf record -a)
PSS_EVERY = 5.0


STATS_WAIT_S = 30.0  # how long the agents' stats files may take to appear after the run


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _group(pgid: int) -> list[int]:
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                stat = Path(f"/proc/{d}/stat").read_text()
            except OSError:
                continue
            fields = stat.rsplit(")", 1)[1].split()
            if int(fields[2]) == pgid:  # field 5 of stat: the process group
                out.append(int(d))
    return out


def _memory(pids: list[int]) -> tuple[int, int]:
    """(PSS, RSS) in bytes summed over `pids` (from /proc/<pid>/smaps_rollup)."""
    pss = rss = 0
    for pid in pids:
        try:
            text = Path(f"/proc/{pid}/smaps_rollup").read_text()
        except OSError:
            continue
        for key, value in re.findall(r"^(Pss|Rss):\s+(\d+) kB", text, re.MULTILINE):
            if key == "Pss":
                pss += int(value) * 1024
            else:
                rss += int(value) * 1024
    return pss, rss


def _pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))] if xs else float("nan")


def _late_by_team(late: dict[str, int], swat: int, scout: int) -> dict[str, int]:
    """The world server's late answers (robot id -> deadlines missed) summed by team: ids
    below `swat` are SWATs, then `scout` SCOUTs, then TARGETs (swarm.world.sim)."""
    out = {"swat": 0, "scout": 0, "target": 0}
    for rid, n in late.items():
        r = int(rid)
        out["swat" if r < swat else "scout" if r < swat + scout else "target"] += int(n)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=170)
    ap.add_argument("--density", choices=DENSITIES, default="fixed",
                    help="constant: the territory grows with the robots (swarm up --density)")
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--algo", default="ks2")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep")
    ap.add_argument("--between", choices=BETWEEN, default=None,
                    help="swarm up's --between (default: the scenario's)")
    ap.add_argument("--defender-nice", type=int, default=None,
                    help="swarm up's --defender-nice (default: its own)")
    ap.add_argument("-o", "--output", default=None)
    args = ap.parse_args()
    if args.output is None:
        args.output = "docs/results/bench_up" + \
            ("_realtime" if args.clock == "realtime" else "") + ".json"
    run_dir = Path(tempfile.mkdtemp(prefix="bench-up-"))
    argv = [sys.executable, "-m", "swarm.cli", "up", "--robots", str(args.robots),
            "--density", args.density, "--steps",
            str(args.steps), "--clock", args.clock, "--seed", str(args.seed), "--viewer",
            "none", "--algo", args.algo,
            "--port", str(_free_port()), "--run-dir", str(run_dir), "--json",
            *(() if args.defender_nice is None else ("--defender-nice", str(args.defender_nice))),
            *(() if args.between is None else ("--between", args.between))]
    t0 = time.monotonic()
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    peak = (0, 0, 0)  # pss, rss, processes (sampled every PSS_EVERY seconds)
    try:
        while proc.poll() is None:
            pids = _group(proc.pid)
            pss, rss = _memory(pids)
            if pss > peak[0]:
                peak = (pss, rss, len(pids))
            time.sleep(PSS_EVERY)
        out, err = proc.communicate()
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    wall = time.monotonic() - t0
    if proc.returncode != 0:
        print(err, file=sys.stderr)
        return 1
    data = json.loads(out.strip().splitlines()[-1])
    live = re.search(r"(\d+)/(\d+) agents live after ([\d.]+) s", err)
    # the agents write their stats as they leave, after the world server's end: a niced
    # agent may still be leaving when `swarm up` returns
    want = int(data.get("swat", 0)) + int(data.get("scout", 0))
    end = time.monotonic() + STATS_WAIT_S
    while len(list((run_dir / "stats").glob("agent-*.json"))) < want and time.monotonic() < end:
        time.sleep(0.2)
    agents = [json.loads(p.read_text()) for p in (run_dir / "stats").glob("agent-*.json")]
    targets = [json.loads(p.read_text()) for p in (run_dir / "stats").glob("target-*.json")]
    lat = [x for a in agents for x in a["latency_s"]]
    ep, srv = data["episode"], data["server"]
    drops: dict[str, int] = {}
    for a in agents:
        for k, v in a["radio_drops"].items():
            drops[k] = drops.get(k, 0) + v
    result = {
        "machine": machine(), "command": "python benchmarks/bench_up.py " + " ".join(sys.argv[1:]),
        "python": platform.python_version(), "robots": args.robots, "density": args.density,
        "steps": args.steps,
        "algo": args.algo, "agents": len(agents), "target_agents": len(targets),
        "robot_processes_live": int(live.group(1)) if live else None,
        "live_after_s": float(live.group(3)) if live else None,
        "world_server_join_s": srv["joined_s"],
        "peak_pss_bytes": peak[0], "rss_at_peak_pss_bytes": peak[1],
        "processes_at_peak": peak[2],
        "latency_p50_s": _pct(lat, 0.5), "latency_p99_s": _pct(lat, 0.99),
        "latency_samples": len(lat),
        "steps_per_s": srv["steps_per_s"], "episode_wall_s": ep["wall_s"],
        "coordination_rounds": ep["rounds"], "triggers": ep["triggers"],
        "messages": ep["messages"], "packets": ep["packets"],
        "radio_drops": drops, "missing_packets": sum(a["missing_packets"] for a in agents),
        "stale_packets": sum(a["stale_packets"] for a in agents),
        # every coalition packet Zenoh delivered to an agent: read, stale, echoed or dropped
        "deliveries": sum(a["packets_heard"] + a["stale_packets"] + a.get("echoes", 0)
                          + sum(a["radio_drops"].values()) for a in agents),
        "subscriptions_max": max((a.get("subscriptions_max", 0) for a in agents), default=0),
        "subscriptions_mean": (sum(a.get("subscriptions_mean", 0.0) for a in agents)
                               / max(len(agents), 1)),
        "late_answers": sum(srv["late"].values()), "lost_agents": srv["lost"],
        "overruns": srv.get("overruns", 0),
        "agent_cpu_s": sum(a["cpu_s"] for a in agents),
        "target_decide_cpu_s": sum(t["decide_s"] for t in targets),
        "agent_cpu_by_phase_s": {k: sum(a[f"cpu_{k}_s"] for a in agents)
                                 for k in ("main", "setup", "decode", "view", "trigger",
                                           "receive", "coalition", "send", "motion")},
        "total_wall_s": wall,
        "score": ep["score"], "captures": ep["captures"], "utility": ep["utility"],
        "run_dir": str(run_dir),
        "clock": args.clock, "seed": args.seed, "between": args.between or "scenario",
        "agent_rounds": sum(a["rounds"] for a in agents),
        "agent_triggers": sum(a["triggers"] for a in agents),
        "round_timeouts": sum(a.get("round_timeouts", 0) for a in agents),
        "views_overtaken": sum(a.get("views_overtaken", 0) for a in agents),
    }
    from swarm.config import load_scenario
    from swarm.episode import run_episode

    cfg = load_scenario("default").scaled(args.robots, args.density)
    result["late_by_team"] = _late_by_team(srv["late"], cfg.swat.count, cfg.scout.count)
    want = run_episode(cfg, args.algo, args.seed, steps=args.steps)  # `swarm sim`'s episode
    if args.clock == "lockstep":
        result["equals_sim"] = all(ep[k] == getattr(want, k) for k in
                                   ("captures", "taken", "score", "utility", "triggers"))
    else:
        result["lockstep_utility"] = want.utility
        result["lockstep_captures"] = want.captures
        result["utility_vs_lockstep"] = ep["utility"] / want.utility if want.utility else None
    Path(args.output).parent.mkdir(parents=True, exist_ok=True)
    Path(args.output).write_text(json.dumps(result, indent=1) + "\n")
    gib = 1024 ** 3
    print(f"{result['robot_processes_live']} robot processes ({result['agents']} defender "
          f"agents, {result['target_agents']} TARGET) live after {result['live_after_s']} s; "
          f"peak PSS "
          f"{peak[0] / gib:.2f} GiB (RSS {peak[1] / gib:.2f} GiB, {peak[2]} processes); "
          f"latency p50 {result['latency_p50_s'] * 1e3:.1f} ms p99 "
          f"{result['latency_p99_s'] * 1e3:.1f} ms; {result['steps_per_s']:.2f} steps/s; "
          f"drops {drops}; missing {result['missing_packets']}, stale "
          f"{result['stale_packets']}, late {result['late_answers']}; agent CPU "
          f"{result['agent_cpu_s']:.0f} s, main thread by phase "
          f"{ {k: round(v, 1) for k, v in result['agent_cpu_by_phase_s'].items()} }; "
          f"wrote {args.output}")
    if args.clock == "realtime":
        per = result["agent_rounds"] / max(result["agent_triggers"], 1)
        print(f"realtime, seed {args.seed}, {args.steps} steps: utility {ep['utility']:.2f} "
              f"(captures {ep['captures']}) against lockstep {result['lockstep_utility']:.2f} "
              f"(captures {result['lockstep_captures']}): "
              f"{100 * (result['utility_vs_lockstep'] or 0):.0f}%; {per:.1f} rounds per "
              f"agent and trigger, {result['round_timeouts']} rounds on timeout, "
              f"{result['views_overtaken']} views overtaken")
    return 0


if __name__ == "__main__":
    sys.exit(main())
