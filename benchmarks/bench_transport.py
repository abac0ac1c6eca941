"""The lockstep protocol of `swarm up` with the algorithm taken out: what transport alone costs.

One process per defender, each a Zenoh client of a router in this process, as `swarm up`
starts them, doing a lockstep agent's transport work and nothing else: on each call of the
clock (a real `RoundGo`) it reads its radio (`ZenohRadio.receive`: the same decoding and
filtering), waits for the packets of the neighbours the call names, broadcasts the packet a
KS-COAL robot sent in that round and answers with a real `RoundDone`. The packets are
recorded from one trigger of KS-COAL in one process, on a snapshot of the default scenario
(the same robots, positions, radio graph and packets), and replayed trigger after trigger.
No view, no problem building, no utility evaluation and no coalition step: a lower bound on
what one coordination round costs this machine at this many processes.

    python benchmarks/bench_transport.py [--rounds 758] [--k 2] [--targets 50] [--seed 0]
        [--step 50] [--control-only | --notify | --sync neighbour] [-o FILE]

`--targets N` adds N idle client sessions, the TARGET processes of a 170-robot run (their
Zenoh threads run even when they have nothing to do); `--control-only` sends no radio
packet, leaving the clock's calls and the answers; `--notify` makes radios that take each
sample in a Python callback, as a realtime agent's does (a lockstep agent's reads Zenoh's
channels: swarm.transport.zenoh). `--sync neighbour` replaces the clock's call and answer
of every round by a neighbour synchronizer (Awerbuch's alpha): the clock calls a trigger's
first round only, each robot starts round r + 1 once it holds round r's packet from every
radio neighbour (a robot with nothing to send sends an empty one, a mark) and answers once,
after the trigger's last round. Prints and writes (default
docs/results/bench_transport.json, bench_transport_control.json,
bench_transport_notify.json or bench_transport_neighbour.json): rounds per wall second and the steps per second they would
allow at the rounds per step of the lockstep bench (docs/results/bench_up.json),
the CPU of the robot processes (every thread) and of this one (router and clock) over the
rounds, packet latency p50/p99, and the packets heard against those the recorded trigger
sends to radio neighbours.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing
import os
import platform
import queue
import resource
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bench_up import _free_port, _pct  # this directory's: the same port and percentile

from swarm.bench.harness import machine

ROUNDS_PER_STEP_FALLBACK = 758 / 50  # docs/results/bench_up.json: rounds / steps
PACKET_WAIT = 2.0  # as agent.runtime: seconds a round waits for an announced packet


def _cpu(pids: list[int]) -> float:
    """CPU seconds (user + system, every thread) used so far by the processes `pids`."""
    tick = os.sysconf("SC_CLK_TCK")
    total = 0
    for pid in pids:
        try:
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        total += int(fields[11]) + int(fields[12])  # utime, stime (fields 14, 15)
    return total / tick


def record_trigger(seed: int, step: int, k: int) -> dict[str, Any]:
    """One trigger of KS-COAL (k) in one process on the default scenario's snapshot, run by
    `run_ks_coal`: per robot its world id, team, position, radio range, neighbours (world
    ids) and, per round, the KsWirePacket it broadcast (None: silent)."""
    from swarm.coalition.runner import ChainBudgets, run_ks_coal
    from swarm.config import load_scenario
    from swarm.episode import snapshot_problem
    from swarm.protocol.messages import KsWirePacket
    from swarm.transport.memory import MemoryNetwork

    class Recording(MemoryNetwork):
        """A MemoryNetwork that keeps what each robot broadcast in each round."""

        def __init__(self, neighbours: Any) -> None:
            super().__init__(neighbours)
            self.sent: list[dict[int, tuple[Any, int]]] = [{}]

        def broadcast(self, sender: int, payload: Any, messages: int) -> None:
            self.sent[-1][sender] = (payload, messages)
            super().broadcast(sender, payload, messages)

        def advance(self) -> None:
            super().advance()
            self.sent.append({})

    cfg = load_scenario("default")
    p = snapshot_problem(cfg, seed, step)
    net = Recording(p.neighbours)
    res = run_ks_coal(p, ChainBudgets().of(p, k, seed), network=net,
                      budget=cfg.coordination.chains_per_round)
    # up to the first silent round after the last broadcast: the rounds run by the clock
    # after it until convergence carry nothing (replayed, they would only thin the load)
    last = max(r for r, sent in enumerate(net.sent[:res.rounds]) if sent)
    rounds = net.sent[:last + 2]
    out = []
    for i, r in enumerate(p.robots):
        scout = r.team == "scout"
        comm = cfg.scout if scout else cfg.swat
        replay: list[Any] = []
        for rnd, sent in enumerate(rounds):
            pkt = sent.get(i)
            replay.append(None if pkt is None else (KsWirePacket.from_ks(
                pkt[0], step=step, trigger=0, round=rnd + 1), pkt[1]))
        out.append({
            "robot": r.id, "team": "scout" if scout else "swat",
            "position": (float(r.pose[0]), float(r.pose[1])) if r.pose else (0.0, 0.0),
            "range": comm.comm_range,
            "neighbours": [p.robots[j].id for j in p.neighbours[i]],
            "packets": replay})
    return {"robots": out, "rounds": len(rounds)}


def floor_agent(spec: dict[str, Any], connect: str, run: str, out_dir: str) -> None:
    """One defender's transport, replaying its recorded packets (see the module docstring)."""
    from agent.runtime import single_threaded

    single_threaded()
    from swarm.launch import settle_gc
    from swarm.protocol import keys
    from swarm.protocol.codec import DropCounter, decode, encode
    from swarm.protocol.messages import EpisodeEnd, RoundDone, RoundGo
    from swarm.transport.zenoh import ZenohRadio, client_session, declare_token, publisher

    robot, team = spec["robot"], spec["team"]
    session = client_session([connect])
    inbox: queue.Queue[bytes] = queue.Queue()
    radio = ZenohRadio(session, run=run, team=team, robot=robot,
                       position=spec["position"], radio_range=spec["range"],
                       notify=(lambda: None) if spec["notify"] else None)
    radio.reach(spec["neighbours"])
    subs = [session.declare_subscriber(k, lambda s: inbox.put(s.payload.to_bytes()))
            for k in (keys.round_go(run, team), keys.episode_end(run))]
    done = publisher(session, keys.round_done(run, team, robot))
    radio.sync()
    token = declare_token(session, keys.alive(run, team, robot))
    neighbours = set(spec["neighbours"])
    packets, drops = spec["packets"], DropCounter()
    early: list[Any] = []
    settle_gc()
    heard = rounds = 0
    c0 = time.thread_time()
    while True:
        msg = decode(inbox.get(timeout=120), drops)
        if isinstance(msg, EpisodeEnd):
            break
        if not isinstance(msg, RoundGo):
            continue
        if spec["neighbour_sync"]:
            n, early = _neighbour_rounds(radio, msg, packets, neighbours, early)
            heard += n
            rounds += len(packets)
            done.put(encode(RoundDone(step=msg.step, trigger=msg.trigger, round=len(packets),
                                      robot=robot, key=0, idle=True, task=-1, sent=False,
                                      packets=0, messages=0, heard=n)))
            continue
        n, early = _await_round(radio, msg.step, msg.round,
                                {s for s in msg.senders if s in neighbours}, early)
        heard += n
        replay = packets[(msg.round - 1) % len(packets)]
        if replay is not None and spec["radio"]:
            pkt, n = replay
            radio.broadcast(dataclasses.replace(pkt, step=msg.step, round=msg.round), n)
        done.put(encode(RoundDone(step=msg.step, trigger=msg.trigger, round=msg.round, robot=robot,
                                  key=0, idle=True, task=-1,
                                  sent=replay is not None and spec["radio"], packets=0, messages=0,
                                  heard=0)))
        rounds += 1
    main_cpu = time.thread_time() - c0
    lat = list(radio.latencies)
    token.undeclare()
    for s in subs:
        s.undeclare()
    radio.close()
    session.close()
    Path(out_dir, f"{robot}.json").write_text(json.dumps(
        {"robot": robot, "rounds": rounds, "heard": heard, "main_cpu_s": main_cpu,
         "drops": radio.drops.as_dict(), "latency_s": lat}))


def _neighbour_rounds(radio: Any, go: Any, packets: list[Any], neighbours: set[int],
                      early: list[Any]) -> tuple[int, list[Any]]:
    """One trigger's rounds under the neighbour synchronizer, from the clock's first call:
    round r + 1 starts once every neighbour's round-r packet or mark is here (or
    PACKET_WAIT passed). Returns (packets heard that were not marks, those of later rounds)."""
    from swarm.protocol.messages import KsWirePacket

    mark = KsWirePacket(step=go.step, trigger=go.trigger, round=0, key=0, utility=0.0,
                           best=None, chains=())
    heard = 0
    for rnd in range(1, len(packets) + 1):
        if rnd > 1:  # the packets (or marks) of round rnd - 1
            n, early = _await_round(radio, go.step, rnd, set(neighbours), early, marks=False)
            heard += n
        replay = packets[rnd - 1]
        pkt, n = replay if replay is not None else (mark, 0)
        radio.broadcast(dataclasses.replace(pkt, step=go.step, round=rnd), n)
    return heard, early


def _await_round(radio: Any, step: int, rnd: int, expect: set[int], early: list[Any],
                 marks: bool = True) -> tuple[int, list[Any]]:
    """Read the radio until every robot of `expect` was heard in round rnd - 1 (or
    PACKET_WAIT passed), as a lockstep agent's inbox does: older packets are stale, later
    ones wait. Returns (the packets of round rnd - 1 heard, not counting empty ones unless
    `marks`; the packets of later rounds)."""
    got, early = early + [e.payload for e in radio.receive()], []
    heard = 0
    end = time.monotonic() + PACKET_WAIT
    while True:
        for pkt in got:
            if pkt.step != step or pkt.round < rnd - 1:
                continue  # stale
            if pkt.round >= rnd:
                early.append(pkt)
            else:
                heard += marks or bool(pkt.chains or pkt.best is not None)
                expect.discard(pkt.sender)
        if not expect or time.monotonic() > end:
            return heard, early
        radio.wait(0.05)
        got = [e.payload for e in radio.receive()]


def idle_session(connect: str, seconds: float) -> None:
    """A TARGET's share of a run: a client session that says nothing."""
    from swarm.transport.zenoh import client_session

    session = client_session([connect])
    time.sleep(seconds)
    session.close()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=758)
    ap.add_argument("--k", type=int, default=2)
    ap.add_argument("--targets", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--step", type=int, default=50)
    ap.add_argument("--control-only", action="store_true",
                    help="the clock's calls and answers alone: no radio packet")
    ap.add_argument("--notify", action="store_true",
                    help="radios that take each sample in a callback, as a realtime agent's")
    ap.add_argument("--sync", choices=("clock", "neighbour"), default="clock",
                    help="clock: the clock calls every round; neighbour: a robot starts a "
                         "round once it holds the round before from every radio neighbour")
    ap.add_argument("-o", "--output", default=None)
    args = ap.parse_args()
    if args.sync == "neighbour" and args.control_only:
        ap.error("--sync neighbour sends packets: it does not go with --control-only")
    if args.output is None:
        args.output = "docs/results/bench_transport" + (
            "_neighbour" if args.sync == "neighbour" else "") + (
            "_control" if args.control_only else "_notify" if args.notify else "") + ".json"
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from swarm.protocol import keys
    from swarm.protocol.codec import DropCounter, decode, encode
    from swarm.protocol.messages import EpisodeEnd, RoundDone, RoundGo
    from swarm.transport.zenoh import Router, client_session, publisher, watch_liveliness

    rec = record_trigger(args.seed, args.step, args.k)
    specs = [{**s, "radio": not args.control_only, "notify": args.notify,
              "neighbour_sync": args.sync == "neighbour"} for s in rec["robots"]]
    per_step = ROUNDS_PER_STEP_FALLBACK
    ref = Path(__file__).resolve().parents[1] / "docs/results/bench_up.json"
    if ref.exists():
        d = json.loads(ref.read_text())
        per_step = d["coordination_rounds"] / d["steps"]
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    run = f"floor-{os.getpid()}"
    out_dir = tempfile.mkdtemp(prefix="bench-transport-")
    router = Router(endpoint)
    clock = client_session([endpoint])
    teams = sorted({s["team"] for s in specs})
    answers: queue.Queue[bytes] = queue.Queue()
    sub = clock.declare_subscriber(keys.rounds_done(run), lambda s: answers.put(
        s.payload.to_bytes()))
    gos = {t: publisher(clock, keys.round_go(run, t)) for t in teams}
    end_pub = publisher(clock, keys.episode_end(run))
    live: set[str] = set()
    tokens = watch_liveliness(clock, keys.alive_all(run),
                              lambda k, up: live.add(k) if up else live.discard(k))
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(["swarm.transport.zenoh", "swarm.protocol.codec",
                                "agent.runtime"])
    procs = [ctx.Process(target=floor_agent, args=(s, endpoint, run, out_dir)) for s in specs]
    procs += [ctx.Process(target=idle_session, args=(endpoint, 3600.0))
              for _ in range(args.targets)]
    neighbours = {s["robot"]: set(s["neighbours"]) for s in specs}
    team_of = {s["robot"]: s["team"] for s in specs}
    expected = 0  # packets the agents must hear: each sender's radio neighbours
    try:
        t_start = time.monotonic()
        for p in procs:
            p.start()
        while len(live) < len(specs):
            if time.monotonic() - t_start > 120:
                raise SystemExit(f"only {len(live)} of {len(specs)} agents live after 120 s")
            time.sleep(0.05)
        live_s = time.monotonic() - t_start
        pids = [p.pid for p in procs if p.pid is not None]
        c_kids0, c_self0 = _cpu(pids), resource.getrusage(resource.RUSAGE_SELF)
        drops = DropCounter()
        got: list[int] = []  # who broadcast in the round before
        t0 = time.monotonic()
        for n in range(args.rounds if args.sync == "clock" else 0):
            rnd, step = n % rec["rounds"] + 1, n // rec["rounds"]
            senders: dict[str, tuple[int, ...]] = {t: () for t in teams} if rnd == 1 else {
                t: tuple(sorted(r for r in got if team_of[r] == t)) for t in teams}
            for t in teams:
                gos[t].put(encode(RoundGo(step=step, trigger=0, round=rnd, stop=False, tasks=(),
                                          senders=senders[t])))
            got = []
            for _ in specs:
                try:
                    msg = decode(answers.get(timeout=60), drops)
                except queue.Empty:
                    raise SystemExit(f"round {rnd}: an agent did not answer within 60 s "
                                     f"(did one die? its log is on this terminal)") from None
                if not isinstance(msg, RoundDone) or msg.round != rnd:
                    raise SystemExit(f"round {rnd}: the clock got {msg!r}")
                if msg.sent:
                    got.append(msg.robot)
                    if rnd < rec["rounds"] and n + 1 < args.rounds:
                        expected += len(neighbours[msg.robot])
        for trig in range(-(-args.rounds // rec["rounds"]) if args.sync == "neighbour" else 0):
            for t in teams:  # one call a trigger; the robots run its rounds themselves
                gos[t].put(encode(RoundGo(step=trig, trigger=0, round=1, stop=False, tasks=(),
                                          senders=())))
            for _ in specs:
                try:
                    msg = decode(answers.get(timeout=120), drops)
                except queue.Empty:
                    raise SystemExit(f"trigger {trig}: an agent did not end it within 120 s") \
                        from None
                if not isinstance(msg, RoundDone):
                    raise SystemExit(f"trigger {trig}: the clock got {msg!r}")
            expected += sum(len(neighbours[s["robot"]]) for s in specs
                            for p in s["packets"][:-1] if p is not None)
        wall = time.monotonic() - t0
        c_self1, c_kids1 = resource.getrusage(resource.RUSAGE_SELF), _cpu(pids)
        end_pub.put(encode(EpisodeEnd(step=0, reason="finished")))
        for p in procs[:len(specs)]:
            p.join(timeout=60)
    finally:
        for p in procs:
            if p.is_alive():
                p.kill()
            if p.pid is not None:
                p.join(timeout=10)
        from multiprocessing import forkserver  # and the fork server, now (as swarm up)

        stop = getattr(getattr(forkserver, "_forkserver", None), "_stop", None)
        if stop is not None:
            stop()
        tokens.undeclare()
        sub.undeclare()
        clock.close()
        router.close()
    stats = [json.loads(f.read_text()) for f in Path(out_dir).glob("*.json")]
    lat = [x for s in stats for x in s["latency_s"]]
    if args.sync == "neighbour":  # whole triggers
        args.rounds = -(-args.rounds // rec["rounds"]) * rec["rounds"]
    rps = args.rounds / wall
    result = {
        "machine": machine(),
        "command": "python benchmarks/bench_transport.py " + " ".join(sys.argv[1:]),
        "python": platform.python_version(), "agents": len(specs),
        "idle_sessions": args.targets, "radio_callbacks": args.notify, "sync": args.sync, "k": args.k, "seed": args.seed, "step": args.step,
        "recorded_rounds": rec["rounds"], "rounds": args.rounds, "live_after_s": live_s,
        "wall_s": wall, "rounds_per_s": rps, "rounds_per_step": per_step,
        "steps_per_s_allowed": rps / per_step,
        "agent_main_cpu_s": sum(s["main_cpu_s"] for s in stats),
        # over the rounds: the robot processes' CPU, every thread (Zenoh's too)
        "robot_processes_cpu_s": c_kids1 - c_kids0,
        "router_and_clock_cpu_s": (c_self1.ru_utime + c_self1.ru_stime)
        - (c_self0.ru_utime + c_self0.ru_stime),
        "packets_heard": sum(s["heard"] for s in stats), "packets_expected": expected,
        "dropped_out_of_range": sum(s["drops"].get("out_of_range", 0) for s in stats),
        "latency_p50_s": _pct(lat, 0.5), "latency_p99_s": _pct(lat, 0.99),
    }
    print(f"{len(specs)} agents + {args.targets} idle sessions live after {live_s:.1f} s; "
          f"{args.rounds} rounds in {wall:.1f} s: {rps:.1f} rounds/s, "
          f"{result['steps_per_s_allowed']:.2f} steps/s at {per_step:.2f} rounds a step; "
          f"robot processes {result['robot_processes_cpu_s']:.0f} CPU-s (agents' main "
          f"threads {result['agent_main_cpu_s']:.0f}), router and clock "
          f"{result['router_and_clock_cpu_s']:.0f}; latency p50 "
          f"{1e3 * result['latency_p50_s']:.1f} ms p99 {1e3 * result['latency_p99_s']:.1f} ms; "
          f"heard {result['packets_heard']} of {expected} packets, dropped as out of range "
          f"{result['dropped_out_of_range']}")
    Path(args.output).parent.mkdir(parents=True, exist_ok=True)
    Path(args.output).write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
