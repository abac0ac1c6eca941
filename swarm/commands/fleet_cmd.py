"""`swarm fleet --fake` (simulated robots over ROS 2) and `swarm export RUN_DIR -o F.mcap`."""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from swarm.commands import add_parser
from swarm.errors import SwarmError

TRAJECTORY = "trajectory.npz"


def register(sub: Any) -> dict[str, Any]:
    from swarm import fleet

    f = add_parser(sub, "fleet")
    fleet.add_arguments(f)
    e = add_parser(sub, "export")
    e.add_argument("run_dir", help="a `swarm up` run directory (it holds trajectory.npz)")
    e.add_argument("-o", "--output", required=True, help="the .mcap file to write")
    return {"fleet": fleet.run, "export": cmd_export}


def cmd_export(args: argparse.Namespace) -> int:
    from swarm.protocol.bag import Trajectory, write_mcap

    src = Path(args.run_dir)
    path = src / TRAJECTORY if src.is_dir() else src
    if not path.is_file():
        raise SwarmError(f"no trajectory in {src} (a `swarm up` run directory has "
                         f"{TRAJECTORY})")
    traj = Trajectory.load(path)
    counts = write_mcap(traj, args.output)
    print(f"wrote {args.output}: {len(traj.steps)} steps, {len(traj.names)} robots, "
          f"{sum(counts.values())} messages on {len(counts)} topics")
    return 0
