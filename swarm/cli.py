"""The `swarm` command line: one parser, one subcommand per job, one-line errors."""
from __future__ import annotations

import argparse
import sys
from collections.abc import Callable

from swarm.errors import SwarmError

Command = Callable[[argparse.Namespace], int]


def _parser() -> tuple[argparse.ArgumentParser, dict[str, Command]]:
    from swarm.commands import (
        bench_cmd,
        credentials,
        fleet_cmd,
        lab_cmd,
        nac_cmd,
        problem_cmds,
        rl_cmd,
        sim_cmd,
        up_cmd,
    )

    parser = argparse.ArgumentParser(
        prog="swarm", description="Distributed K-serial stable coalitions for robot teams.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    handlers: dict[str, Command] = {}
    for module in (problem_cmds, sim_cmd, bench_cmd, nac_cmd, rl_cmd, up_cmd, lab_cmd,
                   credentials, fleet_cmd):
        for name, handler in module.register(sub).items():
            handlers[name] = handler
    return parser, handlers


def main(argv: list[str] | None = None) -> int:
    try:
        parser, handlers = _parser()  # loads $SWARM_PLUGINS (swarm.coalition.registry)
    except SwarmError as e:
        print(f"swarm: error: {e}", file=sys.stderr)
        return 2
    argv = sys.argv[1:] if argv is None else argv
    args = parser.parse_args(argv)
    args.argv = list(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        return handlers[args.command](args)
    except SwarmError as e:
        print(f"swarm {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"swarm {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
