"""KS-COAL's checks of what a neighbour sends: a received chain is well formed or it is
dropped and counted, never a crash (docs/ks_coal.md, "Bad packets").

A chain is (delta, switches left, gain): the delta a tuple of (robot, task) switches of the
problem, robots in increasing order and each once (as the search builds them), the
switches left an int in 1..MAX_CHAIN, the gain a finite float. `ChainSearch.receive` runs
the same rules inline on its hot path.
"""
from __future__ import annotations

import math
from typing import Any

MAX_CHAIN = 64  # a received chain claiming more switches left than this is malformed
BAD = -2  # `own_switch` of a malformed delta


def head_ok(delta: Any, remaining: Any, gain: Any) -> bool:
    """A received chain's delta is a tuple, its switches left an int in 1..MAX_CHAIN and its
    gain a finite float (a bool is not an int here, nor an int a float)."""
    return (type(remaining) is int and 0 < remaining <= MAX_CHAIN
            and type(gain) is float and math.isfinite(gain) and type(delta) is tuple)


def own_switch(delta: tuple[Any, ...], switches: frozenset[tuple[int, int]], i: int) -> int:
    """Where robot i's switch is in a received delta (-1: none), or BAD unless every pair
    is a switch of the problem, its robot and task ints (1.0 == 1 in the set), robots in
    increasing order (so each once)."""
    last = own = -1
    try:
        for pos, pair in enumerate(delta):
            if pair not in switches:  # (an unhashable pair raises TypeError)
                return BAD
            r, t = pair
            if type(r) is not int or type(t) is not int or r <= last:
                return BAD
            last = r
            if r == i:
                own = pos
    except (TypeError, ValueError):
        return BAD
    return own


def own_if_well_formed(chain: Any, switches: frozenset[tuple[int, int]], i: int) -> int:
    """`own_switch` of a received chain's delta, or BAD unless the chain is a well-formed
    triple (`head_ok`)."""
    try:
        delta, remaining, gain = chain
    except (TypeError, ValueError):
        return BAD
    if not head_ok(delta, remaining, gain):
        return BAD
    return own_switch(delta, switches, i)


__all__ = ["BAD", "MAX_CHAIN", "head_ok", "own_if_well_formed", "own_switch"]
