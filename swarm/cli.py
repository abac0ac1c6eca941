"""The `swarm` command line: one parser, one subcommand per job, one-line errors."""
from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable

from swarm.errors import SwarmError

Command = Callable[[argparse.Namespace], int]


def _parser(argv: list[str]) -> tuple[argparse.ArgumentParser, dict[str, Command]]:
    """The parser for `argv`: with a known command first, that command's module registers
    its parsers (only it is imported); otherwise every command is listed by its help
    (`swarm.commands.COMMANDS`), so `swarm --help` imports no command module."""
    import importlib

    from swarm.commands import COMMANDS, explain

    parser = argparse.ArgumentParser(
        prog="swarm", description="Distributed K-serial stable coalitions for robot teams.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    handlers: dict[str, Command] = {}
    chosen = argv[0] if argv and argv[0] in COMMANDS else None
    if chosen is not None:
        module = importlib.import_module(f"swarm.commands.{COMMANDS[chosen][0]}")
        handlers.update(module.register(sub))
    else:
        for name, (_, text) in COMMANDS.items():
            sub.add_parser(name, help=text)
    explain(parser)
    return parser, handlers


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    try:
        parser, handlers = _parser(argv)  # may load $SWARM_PLUGINS (swarm.coalition.registry)
    except SwarmError as e:
        print(f"swarm: error: {e}", file=sys.stderr)
        return 2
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
    except BrokenPipeError:
        # the reader went away (`swarm solve FILE | head -3`): what it did not read is not
        # needed; stdout goes to /dev/null so that the flush at exit does not fail again
        _quiet_stdout()
        return 0


def _quiet_stdout() -> None:
    try:
        fd = os.open(os.devnull, os.O_WRONLY)
        os.dup2(fd, sys.stdout.fileno())
        os.close(fd)
    except (OSError, ValueError):  # no stdout to redirect (closed, or not a file)
        pass


if __name__ == "__main__":
    sys.exit(main())
