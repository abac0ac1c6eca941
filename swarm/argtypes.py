"""argparse types that every command line of the project shares: one-line errors."""
from __future__ import annotations

import argparse
from collections.abc import Callable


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


def at_least_float(minimum: float) -> Callable[[str], float]:
    """An argparse type: a finite number >= `minimum`, else a one-line error."""
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not minimum <= v < float("inf"):
            raise argparse.ArgumentTypeError(f"must be a finite number >= {minimum}, got {v}")
        return v

    return parse


positive = at_least(1)
nonneg = at_least(0)
nonneg_float = at_least_float(0.0)
