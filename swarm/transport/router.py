"""`python -m swarm.transport.router`: one Zenoh router, started with as little as possible
imported (a lab starts one per host at once; `swarm router` is the same with the CLI)."""
from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Sequence


def serve(listen: Sequence[str], connect: Sequence[str], config: str | None) -> int:
    """Run a router until SIGINT or SIGTERM."""
    from swarm.transport.zenoh import Router

    with Router(list(listen), connect=list(connect), config_file=config):
        print(f"zenoh router listening on {', '.join(listen)}; Ctrl-C stops it",
              file=sys.stderr, flush=True)
        try:
            signal.pause()
        except KeyboardInterrupt:
            pass
    return 0


def main(argv: list[str] | None = None) -> int:
    from swarm.launch import leave_with_supervisor

    leave_with_supervisor()
    p = argparse.ArgumentParser(prog="python -m swarm.transport.router")
    p.add_argument("--listen", action="append", default=None)
    p.add_argument("--connect", action="append", default=[])
    p.add_argument("--config", default=None)
    args = p.parse_args(argv)
    from swarm.errors import SwarmError

    try:
        return serve(args.listen or ["tcp/127.0.0.1:7447"], args.connect, args.config)
    except SwarmError as e:
        print(f"swarm router: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
