"""`swarm lab up|down`: rehearse a deployment on one machine, each host a network namespace
(swarm/commands/lab.py; docs/deploy.md, "Rehearse on one machine").

`swarm lab up --hosts H` makes H host namespaces linked to a hub, runs one Zenoh router per
host (connected to the hub's), the world server and the Rerun bridge on the hub, and each
robot's agent on host `robot % H + 1`, connected to that host's router; it runs the episode
and removes everything at the end, on Ctrl-C and on failure. `swarm lab down` removes what a
crashed lab left (every `swarmlab-*` namespace and the processes in it).
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from typing import Any

from swarm.commands import add_parser
from swarm.commands import lab as labnet
from swarm.commands.common import POLICY_HELP, positive
from swarm.commands.supervisor import Supervisor
from swarm.commands.up_cmd import (
    add_nice_argument,
    agents_leave,
    bridge_argv,
    defender_niceness,
    plan_run,
    report,
    wait_bridge,
    world_argv,
)
from swarm.errors import SwarmError
from world_server.options import add_arguments

# the world server's options that `swarm lab up` offers (world_server.options)
LAB_OPTIONS = ("scenario", "robots", "density", "steps", "seed", "clock", "radio", "algo", "k",
               "between", "run", "deadline", "pace")
ROUTER_WAIT_S = 60.0  # a loaded 2-core machine starts 4 routers in 10-20 s
ROUTER = ["-m", "swarm.transport.router"]  # imports only the transport


def register(sub: Any) -> dict[str, Any]:
    lab = add_parser(sub, "lab")
    steps = lab.add_subparsers(dest="lab", metavar="STEP", required=True)
    p = steps.add_parser("up", help="make the hosts, run an episode across them, remove them")
    p.add_argument("--hosts", type=positive, required=True, help="robot hosts (namespaces)")
    add_arguments(p, LAB_OPTIONS, scenario=None, run=None,
                  notes={"robots": "default 170, or the scenario's own count with --scenario",
                         "scenario": "default: the default scenario",
                         "run": "default: lab-<pid>"})
    p.add_argument("--model", default=None, help="the NAC model file every agent loads")
    p.add_argument("--policy", default=None, help=POLICY_HELP)
    p.add_argument("--id", default=None, type=_lab_id,
                   help="the lab's id in its namespace names (4 hex digits; default random)")
    p.add_argument("--run-dir", default=None, help="logs, stats, summary (default: a temp dir)")
    p.add_argument("--rrd", default=None, help="the recording (default: RUN_DIR/swarm.rrd)")
    add_nice_argument(p)
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--force", action="store_true", help="start past the capacity estimate")
    p.add_argument("--secure", action="store_true",
                   help="credentials and certificates made for this run (RUN_DIR/credentials), "
                        "routers with mutual TLS (between them too) and access control, every "
                        "process its team's user")
    down = steps.add_parser("down", help="remove the lab namespaces left on this machine and "
                            "stop the processes in them")
    down.add_argument("--id", default=None, type=_lab_id,
                      help="only lab ID's namespaces (default: every lab's)")
    return {"lab": cmd_lab}


def _lab_id(text: str) -> str:
    if len(text) != 4 or any(c not in "0123456789abcdef" for c in text):
        raise argparse.ArgumentTypeError(f"expected 4 lowercase hex digits, got {text!r}")
    return text


def cmd_lab(args: argparse.Namespace) -> int:
    reason = labnet.can_run()
    if reason:
        raise SwarmError(reason)
    if args.lab == "down":
        left = labnet.leftovers(args.id or "")
        labnet.remove(left)
        print(f"swarm lab down: removed {len(left)} namespace(s)"
              + (f": {', '.join(left)}" if left else ""))
        return 0
    return lab_up(args)


def host_of(robot: int, hosts: int) -> int:
    """The lab host (1..hosts) that runs `robot`'s agent: round robin over world ids."""
    return robot % hosts + 1


def lab_up(args: argparse.Namespace) -> int:
    plan = plan_run(args, f"lab-{os.getpid()}")
    cfg, run_dir = plan.cfg, plan.run_dir
    lab = labnet.Lab(args.hosts, args.id) if args.id else labnet.Lab(args.hosts)
    n = len(plan.defenders) + len(plan.targets)
    print(f"swarm lab up: {args.hosts} hosts + hub ({lab.hub}), {cfg.name}, {n} robot "
          f"processes, {plan.steps} steps, {args.clock} clock, {args.algo}; run {plan.run}, "
          f"logs in {run_dir}", file=sys.stderr)
    envs: dict[str, dict[str, str]] = {}
    config: list[str] = []
    if args.secure:
        from swarm.commands.credentials import USERS, read_env, write_credentials

        lab.scheme = "tls"
        where = run_dir / "credentials"
        write_credentials(where, lab.hub_endpoint(1), force=True, tls=True,
                          hosts=lab.addresses())
        envs = {u: read_env(where / f"{u}.env") for u in USERS}
        config = ["--config", str(where / "router-acl.json5")]
    placement = {r: host_of(r, args.hosts) for r in plan.defenders + plan.targets}
    (run_dir / "inventory.toml").write_text(labnet.inventory(lab, placement))
    swarm = Supervisor(run_dir)
    t0 = time.monotonic()
    lab.up()
    try:
        hub = lab.exec_prefix(lab.hub)
        swarm.spawn("router-hub", [*ROUTER, *config,
                                   *[a for i in range(1, args.hosts + 1)
                                     for a in ("--listen", lab.hub_endpoint(i))]], prefix=hub)
        for i in range(1, args.hosts + 1):
            swarm.spawn(f"router-h{i}", [*ROUTER, *config, "--listen",
                                         lab.host_endpoint(i), "--connect", lab.hub_endpoint(i)],
                        prefix=lab.exec_prefix(lab.host(i)))
        _wait_listening(lab, args.hosts, swarm)
        world = swarm.spawn("world_server", world_argv(args, plan, lab.hub_endpoint(1)),
                            envs.get("world"), prefix=hub)
        bridge = swarm.spawn("viz", bridge_argv(plan, lab.hub_endpoint(1), "none", 9090),
                             envs.get("viewer"), prefix=hub)
        swarm.start_robots(plan, lambda r: lab.host_endpoint(placement[r]), envs,
                           netns_of=lambda r: lab.host(placement[r]),
                           defender_nice=defender_niceness(args.defender_nice, args.clock,
                                                           "none"))
        print(f"swarm lab up: {n} agents started over {args.hosts} hosts after "
              f"{time.monotonic() - t0:.1f} s", file=sys.stderr)
        _wait_world(world, plan.steps, t0)
        if world.returncode != 0:
            raise SwarmError(f"the world server failed (exit {world.returncode}); see "
                             f"{run_dir / 'world_server.log'}")
        wait_bridge(bridge)
        agents_leave(swarm, "swarm lab up")
    except KeyboardInterrupt:
        print("\nswarm lab up: interrupted; stopping every process, removing the hosts",
              file=sys.stderr)
        return 130
    finally:
        swarm.close()
        lab.down()
    return report(args, plan, f" on {args.hosts} hosts",
                  {"lab": {"hosts": args.hosts, "hub": lab.hub, "secure": args.secure,
                           "placement": {str(r): h for r, h in placement.items()},
                           "inventory": str(run_dir / "inventory.toml")}})


def _wait_listening(lab: labnet.Lab, hosts: int, swarm: Supervisor) -> None:
    """Until every router listens (its port open in its namespace), or a clear error."""
    want = [(lab.hub, lab.hub_address(1))] + [(lab.host(i), lab.host_address(i))
                                              for i in range(1, hosts + 1)]
    end = time.monotonic() + ROUTER_WAIT_S
    while want:
        ns, addr = want[0]
        out = subprocess.run(["ip", "netns", "exec", ns, "ss", "-Hltn"], capture_output=True,
                             text=True, check=False)
        if f"{addr}:{labnet.PORT}" in out.stdout:
            want.pop(0)
            continue
        dead = [p for p in swarm.procs if p.poll() is not None]
        if dead or time.monotonic() > end:
            raise SwarmError(f"the router in {ns} is not listening on {addr}:{labnet.PORT} "
                             f"(see the router logs in {swarm.run_dir})")
        time.sleep(0.1)


def _wait_world(world: subprocess.Popen[bytes], steps: int, t0: float) -> None:
    """Until the world server exits; a line every 30 s off a terminal."""
    last = time.monotonic()
    while world.poll() is None:
        time.sleep(0.2)
        if time.monotonic() - last > 30:
            last = time.monotonic()
            print(f"swarm lab up: running, {last - t0:.0f} s", file=sys.stderr)
