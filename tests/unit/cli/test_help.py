"""A command line that explains itself: every option of every command has its help, every
command an example, and every example parses."""
from __future__ import annotations

import argparse
import shlex

import pytest

from swarm.cli import _parser
from swarm.commands import COMMANDS, EXAMPLES


def _parsers() -> list[tuple[str, argparse.ArgumentParser]]:
    out = []

    def walk(p: argparse.ArgumentParser, name: str) -> None:
        out.append((name, p))
        for a in p._actions:
            if isinstance(a, argparse._SubParsersAction):
                for n, sp in a.choices.items():
                    walk(sp, f"{name} {n}".strip())

    for command in COMMANDS:
        parser, _ = _parser([command])
        for a in parser._actions:
            if isinstance(a, argparse._SubParsersAction):
                walk(a.choices[command], command)
    return out


PARSERS = _parsers()


@pytest.mark.parametrize("name,parser", PARSERS, ids=[n for n, _ in PARSERS])
def test_every_option_has_help_and_every_command_an_example(name, parser):
    bare = [a.dest for a in parser._actions
            if not a.help and not isinstance(a, (argparse._HelpAction,
                                                 argparse._SubParsersAction))]
    assert not bare, f"swarm {name}: options without help: {bare}"
    assert parser.epilog and parser.epilog.startswith("examples:"), name
    assert name in EXAMPLES


@pytest.mark.parametrize("example", [e for v in EXAMPLES.values() for e in v])
def test_every_example_parses(example):
    argv = shlex.split(example)
    argv = argv[argv.index("swarm") + 1:]
    parser, _ = _parser(argv)
    args = parser.parse_args(argv)
    assert args.command == argv[0]


def test_help_shows_the_defaults():
    parser = dict(PARSERS)["bench accel"]
    text = parser.format_help()
    assert "(default: 40)" in text and "examples:" in text
