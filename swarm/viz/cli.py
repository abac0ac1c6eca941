"""The Rerun bridge's command line: `python -m swarm.viz` and `swarm viz` (light: rerun is
imported only when the bridge starts)."""
from __future__ import annotations

import argparse
import sys

from swarm.viz.address import GRPC_PORT, web_url

VIEWERS = ("spawn", "web", "none")
__all__ = ["GRPC_PORT", "VIEWERS", "add_arguments", "main", "run", "web_url"]
def _port(text: str) -> int:
    value = int(text)
    if not 1 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"must be a port number (1..65535), got {value}")
    return value


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--connect", default="tcp/127.0.0.1:7447", help="the Zenoh router")
    p.add_argument("--run", default="swarm", help="run id: the keys are swarm/<run>/...")
    p.add_argument("--viewer", choices=VIEWERS, default="spawn",
                   help="a native viewer, the web viewer served on 127.0.0.1, or none (the "
                        "recording only)")
    p.add_argument("--rrd", default=None, help="also write the recording here")
    p.add_argument("--web-port", type=_port, default=9090,
                   help="the web viewer's port with --viewer web")


def run(args: argparse.Namespace) -> int:
    from swarm.viz.bridge import run_bridge

    return run_bridge(args.connect, args.run, args.viewer, args.rrd, args.web_port)


def main(argv: list[str] | None = None) -> int:
    from swarm.launch import leave_with_supervisor

    leave_with_supervisor()
    p = argparse.ArgumentParser(prog="python -m swarm.viz",
                                description="log a running swarm to a Rerun recording")
    add_arguments(p)
    return run(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
