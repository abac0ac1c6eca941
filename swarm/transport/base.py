"""The one transport interface: `Radio`, one robot's end of the medium (docs/architecture.md).

Every algorithm, in-process or in an agent process, speaks to its neighbours through a
`Radio`: it broadcasts one payload per round and receives `Envelope`s. Two media implement
it: `MemoryNetwork` (one `MemoryRadio` per robot; benches, tests, `swarm sim`) and Zenoh
(`swarm.transport.zenoh.ZenohRadio`, one per agent process). One conformance suite
(tests/integration/test_radio_conformance.py) runs against both, and both count traffic
with the same `Counters` rule.
"""
from __future__ import annotations

from collections.abc import Collection, Iterable
from dataclasses import dataclass, field
from typing import Any, Protocol

from swarm.protocol.codec import DropCounter
from swarm.protocol.messages import Point


@dataclass
class Counters:
    """Traffic counters shared by every algorithm so that results are comparable."""

    packets: int = 0  # one per (sender, neighbour, round) with something to say
    messages: int = 0  # chain (or algorithm) messages, counted once per receiving neighbour
    dropped: int = 0  # packets lost on purpose (simulated loss) or refused as malformed
    delivered: int = 0

    def sent(self, recipients: int, messages: int) -> None:
        """Count one broadcast of `messages` algorithm messages to `recipients` neighbours:
        the paper's figures count a packet and its messages once per receiving neighbour."""
        self.packets += recipients
        self.messages += messages * recipients

    def as_dict(self) -> dict[str, int]:
        return {"packets": self.packets, "messages": self.messages,
                "dropped": self.dropped, "delivered": self.delivered}


@dataclass(frozen=True)
class Envelope:
    """A received payload: who sent it (as the medium names robots: a problem index in
    memory, a world id over Zenoh) and how many algorithm messages it bundles."""

    sender: int
    payload: Any
    messages: int = 0
    sent_round: int = field(default=0, compare=False)


class Radio(Protocol):
    """One robot's radio. Positions in metres, timeouts in seconds.

    `counters`: broadcasts counted by `Counters.sent` (once per neighbour reached),
    packets delivered (accepted) and dropped; `drops`: the dropped ones by reason;
    `latencies`: seconds from send to arrival of accepted packets (empty where the medium
    has no clock)."""

    counters: Counters
    drops: DropCounter

    @property
    def position(self) -> Point: ...

    @property
    def latencies(self) -> Collection[float]: ...

    def broadcast(self, payload: Any, messages: int) -> None:
        """Send `payload` (bundling `messages` algorithm messages) to every neighbour."""

    def receive(self) -> list[Envelope]:
        """What arrived since the last call (consumed); one sender's packets in order."""

    def wait(self, timeout: float) -> bool:
        """Block until something may have arrived since the last `receive` (or timeout)."""

    def move(self, position: Iterable[float]) -> None:
        """The robot is now at `position`; later packets are sent and heard from there."""

    def reach(self, neighbours: Collection[int]) -> None:
        """The robots this radio reaches by the team's radio graph (named as `Envelope.
        sender` names them): each broadcast counts them as its recipients, and where the
        medium simulates the range, packets from anyone else are dropped (`not_neighbour`)."""

    def sync(self, timeout: float = 2.0) -> bool:
        """A barrier with the medium: what was sent before has been routed (False: no answer)."""

    def close(self) -> None:
        """Release the radio (idempotent)."""
