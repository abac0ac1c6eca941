"""`python -m world_server`: the world server on its own (`swarm up` starts one too)."""
from __future__ import annotations

import argparse
import logging
import sys

from swarm.config import load_inventory, load_scenario
from swarm.errors import SwarmError
from swarm.protocol.messages import CLOCKS, PLANTS, RADIOS


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m world_server",
                                description="serve one simulated episode to the agents of a run")
    p.add_argument("--connect", default="tcp/127.0.0.1:7447", help="the Zenoh router")
    p.add_argument("--run", default="swarm", help="run id: the keys are swarm/<run>/...")
    p.add_argument("--scenario", default="default", help="a shipped scenario name or a path")
    p.add_argument("--robots", type=int, default=None,
                   help="scale the scenario's team mix to this many robots in all")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=int, default=None, help="default: the scenario's")
    p.add_argument("--clock", choices=CLOCKS, default="lockstep")
    p.add_argument("--radio", choices=RADIOS, default="sim")
    p.add_argument("--algo", default="ks2", help="coalition algorithm of the agents (KS family)")
    p.add_argument("--k", type=int, default=None, help="chain budget for --algo ks")
    p.add_argument("--deadline", type=float, default=10.0,
                   help="seconds to wait for an agent's answer before going on without it")
    p.add_argument("--join-timeout", type=float, default=60.0,
                   help="seconds to wait for every agent before the first step")
    p.add_argument("--viewers", type=int, default=0,
                   help="viewer bridges to wait for (with the agents) before the first step")
    p.add_argument("--targets", choices=("world", "agents"), default="world",
                   help="TARGET robots decided here (world) or each by its own process "
                        "(`python -m agent --target --id I`; swarm up starts them)")
    p.add_argument("--pace", type=float, default=0.0,
                   help="lockstep: at most this many steps per wall second (0: as fast as the "
                        "agents answer); the episode is the same, only slower")
    p.add_argument("--plant", choices=PLANTS, default="sim",
                   help="who moves the bodies: this simulation (sim), or robots over ROS 2 "
                        "(ros2: Twist out on each robot's cmd_vel, poses in; docs/hardware.md)")
    p.add_argument("--inventory", default=None,
                   help="a TOML inventory whose [ros2] tables give the robots' topics, pose "
                        "types and domain (default: /<team>_<id>/pose, PoseStamped, domain 0)")
    p.add_argument("--summary", default=None, help="write the episode summary (JSON) here")
    p.add_argument("--trajectory", default=None,
                   help="write the run step by step (npz; `swarm export` reads it) here")
    p.add_argument("--mcap", default=None, help="write an MCAP recording here while running")
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="world server: %(message)s")
    from world_server.server import WorldServer, write_summary

    try:
        cfg = load_scenario(args.scenario)
        if args.robots is not None:
            cfg = cfg.scaled(args.robots)
        inventory = load_inventory(args.inventory) if args.inventory else None
        server = WorldServer(cfg, args.seed, run=args.run, connect=[args.connect],
                             steps=args.steps, clock=args.clock, radio=args.radio,
                             algo=args.algo, k=args.k, deadline=args.deadline,
                             join_timeout=args.join_timeout, viewers=args.viewers,
                             targets=args.targets, pace=args.pace, plant=args.plant,
                             inventory=inventory, trajectory=args.trajectory, mcap=args.mcap)
    except SwarmError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    try:
        res = server.run_episode()
        if args.summary:
            write_summary(server, args.summary)
        logging.getLogger("world_server").info(
            "episode finished: captures %d, taken %d, score %d, utility %.2f",
            res.captures, res.taken, res.score, res.utility)
    except SwarmError as e:  # e.g. the ROS 2 plant hears no robot
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    finally:
        server.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
