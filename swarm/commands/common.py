"""What the subcommands share: argument types and the end-of-episode line."""
from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

from swarm.episode import EpisodeResult


def at_least(minimum: int) -> Callable[[str], int]:
    """An argparse type: an integer >= `minimum`, else a one-line error."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if v < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {v}")
        return v

    return parse


positive = at_least(1)
nonneg = at_least(0)
MODEL_HELP = "the NAC family's model file (default: the one shipped in the package)"


def format_totals(d: dict[str, Any]) -> str:
    return (f"captures {d['captures']}  taken {d['taken']}  preserved {d['preserved']}  "
            f"score {d['score']}  utility {d['utility']:.2f}  messages {d['messages']}  "
            f"coordination {d['coord_wall_s']:.2f} s")


def print_episode(r: EpisodeResult) -> None:
    print(f"seed {r.seed}: " + format_totals(r.as_dict()) +
          f"  ({r.triggers} triggers, {r.converged} converged, {r.wall_s:.1f} s)")
