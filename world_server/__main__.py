"""`python -m world_server`: the world server on its own (`swarm up` starts one too)."""
from __future__ import annotations

import argparse
import logging
import sys

from swarm.errors import SwarmError
from swarm.launch import leave_with_supervisor
from world_server.options import ServerOptions, add_arguments


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m world_server",
                                description="serve one simulated episode to the agents of a run")
    add_arguments(p)
    return p


def main(argv: list[str] | None = None) -> int:
    leave_with_supervisor()
    opts = ServerOptions.of(parser().parse_args(argv))
    logging.basicConfig(level=logging.INFO, format="world server: %(message)s")
    from world_server.server import start, write_summary

    try:
        server = start(opts)
    except SwarmError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    try:
        res = server.run_episode()
        if opts.summary:
            write_summary(server, opts.summary)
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
