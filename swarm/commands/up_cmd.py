"""`swarm up` (the whole swarm on this host), `swarm router` and `swarm viz`.

`swarm up` starts, in this order: a Zenoh router in this process (listening on loopback),
the world server (`python -m world_server`), the Rerun bridge (`python -m swarm.viz`),
and one OS process per robot: the defenders' agents (agent/runtime.py) and the TARGET
robots' (agent/target.py; the intruders decide in their own processes, on their own
team's keys). Agent processes are forked from a fork server that has imported the agent
code once (`multiprocessing`'s "forkserver" start method): each agent still is its own
process with its own Zenoh session, but it starts in milliseconds and shares the pages of
the imported libraries with the others (docs/runtime.md, memory per process).

Every process it started is stopped at the end, on Ctrl-C and when one fails: first
politely (SIGTERM), then SIGKILL. Logs go to the run directory it prints.
"""
from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from swarm.coalition.algorithms import AGENT_ALGOS
from swarm.coalition.runner import MODEL_ENV
from swarm.commands import capacity
from swarm.commands.common import POLICY_HELP, nonneg, positive, print_episode, use_policy
from swarm.commands.fleet_cmd import TRAJECTORY
from swarm.config import load_inventory, load_scenario
from swarm.episode import EpisodeResult
from swarm.errors import SwarmError
from swarm.launch import call, call_in_netns, call_niced, call_with_env
from swarm.protocol.messages import CLOCKS, PLANTS, RADIOS
from swarm.viz import cli as viz_cli
from swarm.viz.cli import VIEWERS

AGENT = "agent.runtime"  # the agent program, started by name (`swarm.launch.call`)
TARGET_AGENT = "agent.target"  # a TARGET robot's program
# with a live viewer the robot processes run this much nicer than the rest, so that the
# viewer (a browser, on the same cores) keeps up with the run (docs/runtime.md, measured)
VIEWER_FIRST = 10

DEFAULT_ROBOTS = 170
PACE_HELP = ("lockstep: at most this many steps per wall second (0: as fast as the agents "
             "answer); the episode is the same, only slower")


def register(sub: Any) -> dict[str, Any]:
    p = sub.add_parser("up", help="run the swarm on this host: router, world server, one "
                                  "process per robot, Rerun bridge")
    p.add_argument("--robots", type=positive, default=None,
                   help=f"robots in all, the scenario's team mix scaled (default "
                        f"{DEFAULT_ROBOTS}, or the scenario's own count with --scenario)")
    p.add_argument("--scenario", default=None, help="a shipped scenario name or a path")
    p.add_argument("--steps", type=positive, default=None, help="default: the scenario's")
    p.add_argument("--seed", type=nonneg, default=0)
    p.add_argument("--clock", choices=CLOCKS, default="lockstep")
    p.add_argument("--radio", choices=RADIOS, default="sim")
    p.add_argument("--algo", choices=AGENT_ALGOS, default="ks2")
    p.add_argument("--k", type=positive, default=None, help="chain budget for --algo ks")
    p.add_argument("--model", default=None,
                   help="the NAC model file every agent loads (default: the shipped one)")
    p.add_argument("--policy", default=None, help=POLICY_HELP)
    p.add_argument("--viewer", choices=VIEWERS, default=None,
                   help="spawn a native viewer, serve the web viewer on localhost, or none "
                        "(default: spawn where there is a display, else none)")
    p.add_argument("--rrd", default=None, help="the recording (default: RUN_DIR/swarm.rrd)")
    p.add_argument("--web-port", type=positive, default=9090,
                   help="the web viewer's port with --viewer web (on 127.0.0.1)")
    p.add_argument("--port", type=positive, default=7447, help="the router's TCP port")
    p.add_argument("--run", default=None, help="run id (default: up-<pid>)")
    p.add_argument("--run-dir", default=None, help="logs, stats, summary (default: a temp dir)")
    p.add_argument("--deadline", type=float, default=10.0,
                   help="seconds the world server waits for an agent before going on")
    p.add_argument("--pace", type=float, default=0.0, help=PACE_HELP)
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--force", action="store_true",
                   help="start even where the memory and thread estimate says this machine "
                        "cannot hold the run")
    p.add_argument("--secure", action="store_true",
                   help="credentials made for this run (RUN_DIR/credentials), a router with "
                        "mutual TLS and access control, every process its team's user")
    p.add_argument("--plant", choices=PLANTS, default="sim",
                   help="who moves the bodies: this simulation, or robots over ROS 2 "
                        "(Twist on /<team>_<id>/cmd_vel out, poses in; docs/hardware.md)")
    p.add_argument("--inventory", default=None,
                   help="with --plant ros2: a TOML inventory whose [ros2] tables give each "
                        "robot's topics, pose type and domain")
    p.add_argument("--fleet", choices=("none", "fake"), default="none",
                   help="with --plant ros2: also start `swarm fleet --fake` (simulated "
                        "robots) instead of waiting for real ones")
    p.add_argument("--mcap", default=None,
                   help="write an MCAP recording (rosbag2 layout) of the run while it runs")
    r = sub.add_parser("router", help="run a Zenoh router (one per host)")
    r.add_argument("--listen", action="append", default=None,
                   help="endpoint, e.g. tcp/192.168.1.10:7447 (repeatable; default loopback)")
    r.add_argument("--connect", action="append", default=[],
                   help="another host's router (repeatable)")
    r.add_argument("--config", default=None,
                   help="a Zenoh router config file (access control, TLS): deploy/")
    viz_cli.add_arguments(sub.add_parser("viz", help="the Rerun bridge: log a running swarm"))
    return {"up": cmd_up, "router": cmd_router, "viz": viz_cli.run}


# ---------------------------------------------------------------------- swarm up
class Swarm:
    """The processes of one `swarm up`, stopped together (`close`)."""

    def __init__(self, run_dir: Path) -> None:
        self.run_dir = run_dir
        self.procs: list[subprocess.Popen[bytes]] = []
        self.agents: list[Any] = []
        self._logs: list[Any] = []

    def spawn(self, name: str, argv: list[str], env: dict[str, str] | None = None,
              prefix: Sequence[str] = ()) -> subprocess.Popen[bytes]:
        """`python argv` logging to RUN_DIR/NAME.log; `prefix` goes before python (`ip
        netns exec NS` for a lab host)."""
        log = open(self.run_dir / f"{name}.log", "wb")  # noqa: SIM115 (closed in close())
        self._logs.append(log)
        proc = subprocess.Popen([*prefix, sys.executable, *argv], stdout=log,
                                stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL,
                                env=None if env is None else {**os.environ, **env})
        self.procs.append(proc)
        return proc

    def start_agents(self, robots: list[int], endpoint: str | Callable[[int], str], run: str,
                     program: str = AGENT, env_of: Any = None,
                     netns_of: Callable[[int], str] | None = None, nice: int = 0) -> None:
        """One process per robot running `program`'s `main_process` (a defender's agent,
        or `TARGET_AGENT`), forked from the fork server; `endpoint`: its router, or the
        robot's router by robot; `env_of(robot)`: what to add to its environment (its
        credentials), or None; `netns_of(robot)`: the network namespace it joins first (a
        lab host), or None; `nice`: how much lower its CPU priority is (os.nice)."""
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload([AGENT, TARGET_AGENT])
        stats = self.run_dir / "stats"
        stats.mkdir(exist_ok=True)
        prefix = "agent" if program == AGENT else "target"
        for old in (*stats.glob(f"{prefix}-*.json"), *stats.glob(f"{prefix}-*.pid")):
            old.unlink()  # a reused --run-dir: these files are this run's
        for r in robots:
            where = endpoint if isinstance(endpoint, str) else endpoint(r)
            body = (program, "main_process", r, [where], run, 120.0, str(stats),
                    str(self.run_dir / "agents.log"))
            env = {} if env_of is None else env_of(r)
            target: Callable[..., Any] = call
            args: tuple[Any, ...] = body
            if netns_of is not None:
                target, args = call_in_netns, (netns_of(r), env, *body)
            elif env_of is not None:
                target, args = call_with_env, (env, *body)
            if nice:
                target, args = call_niced, (nice, target, *args)
            p = ctx.Process(target=target, name=f"{prefix}-{r}", daemon=False, args=args)
            p.start()
            self.agents.append(p)

    def start_robots(self, plan: Plan, endpoint: str | Callable[[int], str],
                     envs: dict[str, dict[str, str]],
                     netns_of: Callable[[int], str] | None = None, nice: int = 0) -> None:
        """Every robot of `plan`: the defenders' agents, then the TARGETs', each with its
        team's entry of `envs` (user -> credentials; empty: none), at `nice`."""
        n_swat = plan.cfg.swat.count
        self.start_agents(plan.defenders, endpoint, plan.run,
                          env_of=(lambda r: envs["swat" if r < n_swat else "scout"])
                          if envs else None, netns_of=netns_of, nice=nice)
        self.start_agents(plan.targets, endpoint, plan.run, TARGET_AGENT,
                          env_of=(lambda r: envs["target"]) if envs else None,
                          netns_of=netns_of, nice=nice)

    def close(self, grace: float = 5.0) -> None:
        """Stop every process started here: SIGTERM, then SIGKILL after `grace` seconds."""
        alive = [p for p in self.procs if p.poll() is None]
        for p in alive:
            p.terminate()
        for a in self.agents:
            if a.is_alive():
                a.terminate()
        end = time.monotonic() + grace
        for p in alive:
            try:
                p.wait(timeout=max(0.0, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for a in self.agents:
            a.join(timeout=max(0.0, end - time.monotonic()))
            if a.is_alive():
                a.kill()
                a.join()
        if self.agents:  # the fork server too, now rather than when it notices we left
            from multiprocessing import forkserver

            stop = getattr(getattr(forkserver, "_forkserver", None), "_stop", None)
            if stop is not None:
                stop()
        for log in self._logs:
            log.close()


def _display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


@dataclass(frozen=True)
class Plan:
    """What a run of `swarm up` (or `swarm lab up`) will start, from its arguments."""

    cfg: Any  # ScenarioCfg
    robots: int | None  # --robots as the world server takes it
    defenders: list[int]
    targets: list[int]
    run: str
    run_dir: Path
    rrd: Path
    steps: int
    summary: Path


def plan_run(args: argparse.Namespace, default_run: str) -> Plan:
    """The scenario, the robots and the run's files; refuses (capacity) before anything
    starts. Also hands --model and --policy to every process of the run."""
    cfg = load_scenario(args.scenario or "default")
    robots = args.robots if args.robots is not None else (None if args.scenario else DEFAULT_ROBOTS)
    if robots is not None:
        cfg = cfg.scaled(robots)
    defenders = list(range(cfg.swat.count + cfg.scout.count))
    targets = list(range(len(defenders), len(defenders) + cfg.target.count))
    capacity.check(len(defenders) + len(targets), args.force)  # before anything starts
    run = args.run or default_run
    run_dir = Path(args.run_dir or tempfile.mkdtemp(prefix=f"swarm-{run}-"))
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "summary.json").unlink(missing_ok=True)
    rrd = Path(args.rrd) if args.rrd else run_dir / "swarm.rrd"
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"  # for the fork server and the children (docs/runtime.md)
    if args.model:
        model = Path(args.model).resolve()
        if not model.is_file():
            raise SwarmError(f"no NAC model file {args.model}")
        os.environ[MODEL_ENV] = str(model)  # the agents' (swarm.coalition.runner.nac_start)
    use_policy(args.policy)  # the agents' too (swarm.coalition.runner.rl_plan)
    return Plan(cfg, robots, defenders, targets, run, run_dir, rrd,
                args.steps or cfg.world.steps, run_dir / "summary.json")


def scenario_argv(args: argparse.Namespace, plan: Plan) -> list[str]:
    """--scenario and --robots as the world server and the fake fleet take them."""
    scen = ["--scenario", args.scenario or "default"]
    return scen + (["--robots", str(plan.robots)] if plan.robots is not None else [])


def world_argv(args: argparse.Namespace, plan: Plan, endpoint: str) -> list[str]:
    """The world server's command line (after python)."""
    return ["-m", "world_server", "--connect", endpoint, "--run", plan.run,
            *scenario_argv(args, plan), "--seed",
            str(args.seed), "--steps", str(plan.steps), "--clock", args.clock, "--radio",
            args.radio, "--algo", args.algo, "--deadline", str(args.deadline), "--summary",
            str(plan.summary), "--viewers", "1", "--targets", "agents",
            *(["--k", str(args.k)] if args.k else []),
            *(["--pace", str(args.pace)] if args.pace else []),
            "--trajectory", str(plan.run_dir / TRAJECTORY),
            "--plant", getattr(args, "plant", "sim"),
            *(["--inventory", str(args.inventory)] if getattr(args, "inventory", None) else []),
            *(["--mcap", str(args.mcap)] if getattr(args, "mcap", None) else [])]


def fleet_argv(args: argparse.Namespace, plan: Plan, endpoint: str) -> list[str]:
    """The fake fleet's command line (after python), for --fleet fake."""
    return ["-m", "swarm.fleet", "--fake", "--connect", endpoint, *scenario_argv(args, plan),
            "--clock", args.clock,
            *(["--inventory", str(args.inventory)] if args.inventory else [])]


def bridge_argv(plan: Plan, endpoint: str, viewer: str, web_port: int) -> list[str]:
    return ["-m", "swarm.viz", "--connect", endpoint, "--run", plan.run, "--viewer", viewer,
            "--rrd", str(plan.rrd), "--web-port", str(web_port)]


def wait_bridge(bridge: subprocess.Popen[bytes]) -> None:
    try:
        bridge.wait(timeout=60)
    except subprocess.TimeoutExpired:
        print("swarm up: the Rerun bridge did not finish within 60 s; stopping it",
              file=sys.stderr)


def report(args: argparse.Namespace, plan: Plan, where: str, extra: dict[str, Any]) -> int:
    """Print the run's summary (one JSON object with --json) and return 0."""
    data = json.loads(plan.summary.read_text())
    if args.json:
        print(json.dumps({**data, **extra, "recording": str(plan.rrd),
                          "run_dir": str(plan.run_dir)}))
        return 0
    cfg = plan.cfg
    ep = data["episode"]
    res = EpisodeResult(**{k: ep[k] for k in EpisodeResult.__dataclass_fields__ if k in ep})
    print_episode(res)
    srv = data["server"]
    print(f"episode finished: {cfg.name}, {cfg.swat.count} SWAT, {cfg.scout.count} SCOUT, "
          f"{cfg.target.count} TARGET, {plan.steps} steps, coordination by {args.algo} over "
          f"Zenoh ({len(plan.defenders) + len(plan.targets)} robot processes{where}, "
          f"{args.clock} clock, {srv['steps_per_s']:.2f} steps/s, {len(srv['lost'])} agents "
          f"lost)")
    print(f"recording: {plan.rrd}" + ("" if plan.rrd.exists() else " (not written: see the viz log)"))
    return 0


def cmd_up(args: argparse.Namespace) -> int:
    from swarm.transport.zenoh import Router

    if args.plant == "ros2" and args.secure:
        raise SwarmError("--plant ros2 does not run with --secure yet: the access control has "
                         "no rule for ROS 2 keys (docs/hardware.md)")
    if args.plant != "ros2" and (args.fleet != "none" or args.inventory):
        raise SwarmError("--fleet and --inventory go with --plant ros2")
    plan = plan_run(args, f"up-{os.getpid()}")
    cfg, run, run_dir = plan.cfg, plan.run, plan.run_dir
    if args.inventory:  # a bad inventory is one line here, before anything starts
        from swarm.protocol import ros2

        ros2.ros_robots(ros2.teams_of(cfg.swat.count, cfg.scout.count, cfg.target.count),
                        load_inventory(args.inventory))
    viewer = args.viewer or ("spawn" if _display() else "none")
    endpoint = f"tcp/127.0.0.1:{args.port}"
    print(f"swarm up: {cfg.name}, {cfg.swat.count} SWAT + {cfg.scout.count} SCOUT + "
          f"{cfg.target.count} TARGET agents (one process each), {plan.steps} steps, "
          f"{args.clock} clock, {args.algo}; run {run}, logs in {run_dir}", file=sys.stderr)
    if viewer == "web":
        print(f"swarm up: the live run opens at {viz_cli.web_url(args.web_port)}",
              file=sys.stderr)
    swarm = Swarm(run_dir)
    envs: dict[str, dict[str, str]] = {}
    config = None
    if args.secure:
        from swarm.commands.credentials import read_env, write_credentials

        endpoint = f"tls/127.0.0.1:{args.port}"
        where = run_dir / "credentials"
        write_credentials(where, endpoint, force=True, tls=True)
        envs = {u: read_env(where / f"{u}.env") for u in ("world", "viewer", "swat", "scout",
                                                         "target")}
        config = str(where / "router-acl.json5")
    router = Router(endpoint, config_file=config)
    t0 = time.monotonic()
    try:
        if args.fleet == "fake":
            swarm.spawn("fleet", fleet_argv(args, plan, endpoint))
        world = swarm.spawn("world_server", world_argv(args, plan, endpoint),
                            envs.get("world"))
        bridge = swarm.spawn("viz", bridge_argv(plan, endpoint, viewer, args.web_port),
                             envs.get("viewer"))
        swarm.start_robots(plan, endpoint, envs,
                           nice=VIEWER_FIRST if viewer in ("spawn", "web") else 0)
        _follow(router, run, {"swat": cfg.swat.count, "scout": cfg.scout.count,
                              "target": cfg.target.count}, plan.steps, world, t0)
        if world.returncode != 0:
            raise SwarmError(f"the world server failed (exit {world.returncode}); see "
                             f"{run_dir / 'world_server.log'}")
        wait_bridge(bridge)
    except KeyboardInterrupt:
        print("\nswarm up: interrupted; stopping every process", file=sys.stderr)
        return 130
    finally:
        swarm.close()
        router.close()
    return report(args, plan, "", {})


def _follow(router: Any, run: str, teams: dict[str, int], steps: int,
            world: subprocess.Popen[bytes], t0: float) -> None:
    """Show progress until the world server exits: agents coming up, then the live bar
    (`progress_line`): on a terminal one line rewritten in place, else a line every 10%."""
    from swarm.protocol import keys
    from swarm.protocol.codec import decode
    from swarm.protocol.messages import WorldState
    from swarm.transport.zenoh import watch_liveliness

    live: dict[str, set[int]] = {team: set() for team in teams}
    state: dict[str, Any] = {"msg": None}
    rate = _Rate()
    agents = sum(teams.values())

    def alive(key: str, up: bool) -> None:
        who = keys.alive_robot(key)
        if who is not None and who[0] in live:  # agents only, not the bridge
            (live[who[0]].add if up else live[who[0]].discard)(who[1])

    def on_state(sample: Any) -> None:
        msg = decode(sample.payload.to_bytes())
        if isinstance(msg, WorldState) and (state["msg"] is None
                                            or msg.step > state["msg"].step):
            state["msg"] = msg
            rate.mark(msg.step, time.monotonic())

    session = router.session
    watch = watch_liveliness(session, keys.alive_all(run), alive)
    sub = session.declare_subscriber(keys.world_state(run), on_state)
    bar = _Progress()
    try:
        announced = False
        reported = 0
        while world.poll() is None:
            time.sleep(0.2)
            up = {team: len(ids) for team, ids in live.items()}
            msg = state["msg"]
            if not announced:
                bar.show(f"agents live {sum(up.values())}/{agents}")
                if sum(up.values()) >= agents or msg is not None:
                    announced = True
                    bar.done(f"swarm up: {sum(up.values())}/{agents} agents live after "
                             f"{time.monotonic() - t0:.1f} s")
                continue
            if msg is None:
                continue
            text = progress_line(msg.step + 1, steps, rate.per_s(), up, teams, msg.score,
                                 msg.captures, msg.taken)
            bar.show(text)
            tenth = (msg.step + 1) * 10 // max(steps, 1)
            if not bar.tty and tenth > reported:  # a log line every 10% off a terminal
                reported = tenth
                print(f"swarm up: {text}, {time.monotonic() - t0:.0f} s", file=sys.stderr)
        bar.done(None)
    finally:
        sub.undeclare()
        watch.undeclare()


def progress_line(step: int, steps: int, per_s: float | None, up: dict[str, int],
                  teams: dict[str, int], score: int, captures: int, taken: int,
                  width: int = 20) -> str:
    """`[#####---------------] step 50/200  0.42 steps/s  ETA 6m  live swat 100/100
    scout 20/20  score 48 (captures 48, taken 0)`."""
    done = min(max(step, 0), steps)
    filled = done * width // max(steps, 1)
    bar = "#" * filled + "-" * (width - filled)
    speed = "-- steps/s" if not per_s else f"{per_s:.2f} steps/s"
    eta = "" if not per_s else f"  ETA {_duration((steps - done) / per_s)}"
    alive = " ".join(f"{team} {up.get(team, 0)}/{n}" for team, n in teams.items())
    return (f"[{bar}] step {done}/{steps}  {speed}{eta}  live {alive}  "
            f"score {score} (captures {captures}, taken {taken})")


def _duration(seconds: float) -> str:
    s = round(seconds)
    return f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s}s"


class _Rate:
    """Steps per wall second over the last `window` steps."""

    def __init__(self, window: int = 10) -> None:
        self.marks: list[tuple[int, float]] = []
        self.window = window

    def mark(self, step: int, now: float) -> None:
        self.marks = [*self.marks[-self.window:], (step, now)]

    def per_s(self) -> float | None:
        if len(self.marks) < 2:
            return None
        (s0, t0), (s1, t1) = self.marks[0], self.marks[-1]
        return (s1 - s0) / (t1 - t0) if t1 > t0 else None


class _Progress:
    """One status line on a terminal (rewritten in place); plain lines otherwise."""

    def __init__(self) -> None:
        self.tty = sys.stderr.isatty()

    def show(self, text: str) -> None:
        if self.tty:
            sys.stderr.write("\r\033[K" + text)
            sys.stderr.flush()

    def done(self, text: str | None) -> None:
        if self.tty:
            sys.stderr.write("\r\033[K")
        if text:
            print(text, file=sys.stderr)


# ---------------------------------------------------------------------- router, viz
def cmd_router(args: argparse.Namespace) -> int:
    from swarm.transport.router import serve

    return serve(args.listen or ["tcp/127.0.0.1:7447"], args.connect, args.config)