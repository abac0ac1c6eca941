"""`swarm up` (the whole swarm on this host), `swarm router` and `swarm viz`.

`swarm up` starts, in this order: a Zenoh router in this process (listening on loopback),
the world server (`python -m world_server`, its options from `world_server.options`), the
Rerun bridge (`python -m swarm.viz`), and one OS process per robot: the defenders' agents
(`agent.runtime`) and the TARGET robots' (`agent.target`; the intruders decide in their own
processes, on their own team's keys). The processes are the `Supervisor`'s
(`swarm.commands.supervisor`): stopped at the end, on Ctrl-C and when one fails, and
ending by themselves should this process die. The live bar is `swarm.commands.progress`'s.
Logs go to the run directory it prints.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from swarm.coalition.algorithms import algorithm
from swarm.commands import add_parser, capacity
from swarm.commands.common import POLICY_HELP, nonneg, positive, print_episode, use_policy
from swarm.commands.fleet_cmd import TRAJECTORY
from swarm.commands.progress import follow
from swarm.commands.supervisor import RunPlan, Supervisor
from swarm.config import load_inventory, load_scenario
from swarm.episode import EpisodeResult
from swarm.errors import SwarmError
from swarm.nac.algorithms import MODEL_ENV
from swarm.viz import cli as viz_cli
from swarm.viz.cli import VIEWERS
from world_server.options import ServerOptions, add_arguments

# the defenders' agents run this much nicer (os.nice) than the world's side -- the world
# server, the routers, the viewer bridge and viewer, the TARGET processes -- so that on a
# loaded machine the world keeps its clock and the viewer keeps up (docs/runtime.md, "The
# world keeps time"); --defender-nice 0 runs everything at one priority. A headless
# lockstep run has neither a clock to keep nor a viewer, and its episode is `swarm sim`'s
# whatever the priorities: there the default is 0, which finishes it sooner (measured,
# docs/runtime.md)
DEFENDER_NICENESS = 10


def add_nice_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--defender-nice", type=nonneg, default=None,
                   help="how much lower the defenders' agents' CPU priority is than the "
                        "world's side (world server, routers, viewer, TARGETs), so that the "
                        "world keeps its clock on a loaded machine; 0: all alike (default "
                        f"{DEFENDER_NICENESS} under the realtime clock or with a viewer, "
                        "else 0)")


def defender_niceness(given: int | None, clock: str, viewer: str) -> int:
    """--defender-nice as given, else its default for this clock and viewer (above)."""
    if given is not None:
        return given
    return DEFENDER_NICENESS if clock == "realtime" or viewer != "none" else 0


DEFAULT_ROBOTS = 170
AGENTS_LEAVE_S = 30.0  # how long the agents have to leave after the episode's end
# the world server's options that `swarm up` offers (world_server.options); it sets the rest
UP_OPTIONS = ("scenario", "robots", "density", "steps", "seed", "clock", "radio", "algo", "k",
              "between", "run", "deadline", "pace", "plant", "inventory", "mcap")


def register(sub: Any) -> dict[str, Any]:
    p = add_parser(sub, "up")
    add_arguments(p, UP_OPTIONS, scenario=None, run=None,
                  notes={"robots": f"default {DEFAULT_ROBOTS}, or the scenario's own count "
                                   f"with --scenario",
                         "scenario": "default: the default scenario",
                         "run": "default: up-<pid>"})
    p.add_argument("--model", default=None,
                   help="the NAC model file every agent loads (default: the shipped one)")
    p.add_argument("--policy", default=None, help=POLICY_HELP)
    p.add_argument("--viewer", choices=VIEWERS, default=None,
                   help="spawn a native viewer, serve the web viewer on localhost, or none "
                        "(default: spawn where there is a display, else none)")
    p.add_argument("--rrd", default=None, help="the recording (default: RUN_DIR/swarm.rrd)")
    add_nice_argument(p)
    p.add_argument("--web-port", type=positive, default=9090,
                   help="the web viewer's port with --viewer web (on 127.0.0.1)")
    p.add_argument("--port", type=positive, default=7447, help="the router's TCP port")
    p.add_argument("--run-dir", default=None, help="logs, stats, summary (default: a temp dir)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--force", action="store_true",
                   help="start even where the memory and thread estimate says this machine "
                        "cannot hold the run")
    p.add_argument("--secure", action="store_true",
                   help="credentials made for this run (RUN_DIR/credentials), a router with "
                        "mutual TLS and access control, every process its team's user")
    p.add_argument("--fleet", choices=("none", "fake"), default="none",
                   help="with --plant ros2: also start `swarm fleet --fake` (simulated "
                        "robots) instead of waiting for real ones")
    r = add_parser(sub, "router")
    r.add_argument("--listen", action="append", default=None,
                   help="endpoint, e.g. tcp/192.168.1.10:7447 (repeatable; default loopback)")
    r.add_argument("--connect", action="append", default=[],
                   help="another host's router (repeatable)")
    r.add_argument("--config", default=None,
                   help="a Zenoh router config file (access control, TLS): deploy/")
    viz_cli.add_arguments(add_parser(sub, "viz"))
    return {"up": cmd_up, "router": cmd_router, "viz": viz_cli.run}


# ---------------------------------------------------------------------- swarm up
def _display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def plan_run(args: argparse.Namespace, default_run: str) -> RunPlan:
    """The scenario, the robots and the run's files; refuses (capacity) before anything
    starts. Also hands --model and --policy to every process of the run."""
    algorithm(args.algo).check_k(args.k)
    cfg = load_scenario(args.scenario or "default")
    robots = args.robots if args.robots is not None else (None if args.scenario else DEFAULT_ROBOTS)
    if robots is not None:
        cfg = cfg.scaled(robots, args.density)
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
        os.environ[MODEL_ENV] = str(model)  # the agents' (swarm.nac.algorithms.nac_start)
    use_policy(args.policy)  # the agents' too (swarm.rl.algorithm.rl_plan)
    return RunPlan(cfg, robots, defenders, targets, run, run_dir, rrd,
                args.steps or cfg.world.steps, run_dir / "summary.json")


def scenario_argv(args: argparse.Namespace, plan: RunPlan) -> list[str]:
    """--scenario, --robots and --density as the world server and the fake fleet take them."""
    scen = ["--scenario", args.scenario or "default"]
    if plan.robots is None:
        return scen
    return scen + ["--robots", str(plan.robots), "--density", args.density]


def world_argv(args: argparse.Namespace, plan: RunPlan, endpoint: str) -> list[str]:
    """The world server's command line (after python): the options the command took, and
    what the run decides (its router, id, files; one viewer bridge; TARGETs as agents)."""
    opts = ServerOptions.of(args, connect=endpoint, run=plan.run,
                            scenario=args.scenario or "default", robots=plan.robots,
                            steps=plan.steps, summary=str(plan.summary), viewers=1,
                            targets="agents", trajectory=str(plan.run_dir / TRAJECTORY))
    return ["-m", "world_server", *opts.argv()]


def fleet_argv(args: argparse.Namespace, plan: RunPlan, endpoint: str) -> list[str]:
    """The fake fleet's command line (after python), for --fleet fake."""
    return ["-m", "swarm.fleet", "--fake", "--connect", endpoint, *scenario_argv(args, plan),
            "--clock", args.clock,
            *(["--inventory", str(args.inventory)] if args.inventory else [])]


def bridge_argv(plan: RunPlan, endpoint: str, viewer: str, web_port: int) -> list[str]:
    return ["-m", "swarm.viz", "--connect", endpoint, "--run", plan.run, "--viewer", viewer,
            "--rrd", str(plan.rrd), "--web-port", str(web_port)]


def agents_leave(swarm: Supervisor, prog: str) -> None:
    """After the episode's end: the agents' time to leave on their own (writing their stats
    and profiles) before the supervisor stops what is left."""
    left = swarm.wait_agents(AGENTS_LEAVE_S)
    if left:
        print(f"{prog}: {left} agents still running {AGENTS_LEAVE_S:.0f} s after the "
              f"episode's end; stopping them (their stats are lost)", file=sys.stderr)


def wait_bridge(bridge: subprocess.Popen[bytes]) -> None:
    try:
        bridge.wait(timeout=60)
    except subprocess.TimeoutExpired:
        print("swarm up: the Rerun bridge did not finish within 60 s; stopping it",
              file=sys.stderr)


def report(args: argparse.Namespace, plan: RunPlan, where: str,
           extra: dict[str, Any]) -> int:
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
    swarm = Supervisor(run_dir)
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
                           defender_nice=defender_niceness(args.defender_nice, args.clock,
                                                           viewer))
        follow(router, run, {"swat": cfg.swat.count, "scout": cfg.scout.count,
                              "target": cfg.target.count}, plan.steps, world, t0)
        if world.returncode != 0:
            raise SwarmError(f"the world server failed (exit {world.returncode}); see "
                             f"{run_dir / 'world_server.log'}")
        wait_bridge(bridge)
        agents_leave(swarm, "swarm up")
    except KeyboardInterrupt:
        print("\nswarm up: interrupted; stopping every process", file=sys.stderr)
        return 130
    finally:
        swarm.close()
        router.close()
    return report(args, plan, "", {})


# ---------------------------------------------------------------------- router, viz
def cmd_router(args: argparse.Namespace) -> int:
    from swarm.transport.router import serve

    return serve(args.listen or ["tcp/127.0.0.1:7447"], args.connect, args.config)