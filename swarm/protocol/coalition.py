"""The coalition packets robots exchange, as wire types (docs/protocol.md).

`KsPacket` is what one KS-COAL robot says in one round; `KsWirePacket`
(`swarm.protocol.messages`) wraps it with the radio's header to cross a process boundary.
They are defined here, below the algorithms, so that the protocol never imports
`swarm.coalition`: the algorithms build and read these types, the codec checks them.
"""
from __future__ import annotations

from dataclasses import dataclass

Delta = tuple[tuple[int, int], ...]  # sorted (robot index, task index) pairs: a chain's effect
Chain = tuple[Delta, int, float]  # (delta, switches still allowed, gain of the delta)


@dataclass(frozen=True)
class KsPacket:
    """Everything one robot says in one round (bundled chains + consensus)."""

    key: int  # fingerprint of the sender's best; the base of its chains
    utility: float  # rho of the sender's best
    best: tuple[int, ...] | None  # the sender's best, sent when it changed (or on refresh)
    # (delta, switches still allowed, gain of the delta on the base); last robot = sender
    chains: tuple[Chain, ...]

    @property
    def messages(self) -> int:
        """Chain messages in the packet; a best assignment alone counts as one message."""
        return len(self.chains) + (1 if self.best is not None and not self.chains else 0)
