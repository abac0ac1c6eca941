"""The wire half of a radio over bytes: `Header` stamps and encodes what a robot sends,
`PacketFilter` decodes what it hears and drops (and counts, by reason) what is malformed,
of another run or team, its own echo, from a robot its radio graph does not link, or
(simulated radio) from a sender farther than the radio range. Pure: no socket, no clock
but the send stamp; `swarm.transport.zenoh.ZenohRadio` puts them on the wire.
"""
from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Iterable

from swarm.protocol import keys
from swarm.protocol.codec import DropCounter, decode_envelope, encode, radio_head, unpack
from swarm.protocol.messages import Cell, Point, RadioHeader, RadioPacket
from swarm.transport.base import Counters


def as_point(position: Iterable[float]) -> Point:
    """The first two coordinates of `position` as a finite (x, y) float pair, metres."""
    x, y = (float(v) for v in list(position)[:2])
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"position must be finite, got {(x, y)}")
    return (x, y)


class PacketFilter:
    """The receiving half of a radio over bytes: bytes in, accepted packets out.

    `radio_range` None (or 0) disables the exact range check (team-wide radio, `--radio
    real`); `neighbours` (world ids, None: anyone) is the radio graph of the trigger."""

    def __init__(self, run: str, team: str, robot: int, radio_range: float | None,
                 counters: Counters, drops: DropCounter) -> None:
        self.run, self.team, self.robot = run, team, robot
        self.radio_range = radio_range or None  # 0 is team-wide, as TeamCfg.comm_range
        self.counters, self.drops = counters, drops
        self.echoes = 0  # own packets heard back (Zenoh delivers them); not drops
        self.neighbours: frozenset[int] | None = None

    def order(self, packets: list[RadioPacket]) -> list[RadioPacket]:
        """Accepted packets, counted as delivered, in (sender, seq) order."""
        packets.sort(key=lambda p: (p.sender, p.seq))
        self.counters.delivered += len(packets)
        return packets

    def one(self, data: object, here: Point) -> RadioPacket | None:
        """The packet in `data` if it is accepted, else None (counted).

        Unpacked once; the header is read first (`radio_head`): an own echo, (with a range)
        a sender out of range, or a robot the radio graph does not link is dropped before
        its fields are checked. Most of what the cell keys deliver is out of range, and
        its chains need not be checked."""
        env = unpack(data)
        if isinstance(env, str):
            self._drop(env)
            return None
        head = radio_head(env)
        if head is not None and head[0] == self.run and head[1] == self.team:
            if head[2] == self.robot:
                self.echoes += 1
                return None
            # written so that a NaN distance is refused too
            if self.radio_range is not None and not math.dist(head[3:], here) <= self.radio_range:
                self._drop("out_of_range")
                return None
            if self.neighbours is not None and head[2] not in self.neighbours:
                self._drop("not_neighbour")
                return None
        msg = decode_envelope(env)
        if isinstance(msg, str):
            self._drop(msg)
            return None
        # a decoded RadioHeader had a header (`radio_head` reads what `decode_envelope`
        # accepts), so an echo, a sender out of range or one not linked is dropped above
        reason = self._refusal(msg)
        if reason is None:
            assert isinstance(msg, RadioHeader)
            return msg
        self._drop(reason)
        return None

    def _drop(self, reason: str) -> None:
        self.drops.add(reason)
        self.counters.dropped += 1

    def _refusal(self, msg: object) -> str | None:
        if not isinstance(msg, RadioHeader):
            return "not_coalition"
        if msg.run != self.run:
            return "foreign_run"
        if msg.team != self.team:
            return "foreign_team"
        return None


class Header:
    """The sending half shared by every radio: stamps run, team, sender, seq, cell and
    position on a packet and encodes it. `radio_range` None or 0 (team-wide) publishes on
    cell (0, 0); else on the sender's cell of side `keys.cell_side(radio_range)`."""

    def __init__(self, run: str, team: str, robot: int, radio_range: float | None) -> None:
        self.run, self.team = keys.check_name(run, "run id"), keys.check_name(team, "team")
        self.robot, self.radio_range = robot, radio_range or None  # None: team-wide
        self.cell_side = None if self.radio_range is None else keys.cell_side(self.radio_range)
        self.seq = 0

    def cell(self, position: Point) -> Cell:
        return (0, 0) if self.cell_side is None else keys.cell_of(position, self.cell_side)

    def stamp(self, packet: RadioPacket, position: Point) -> tuple[RadioPacket, bytes]:
        pkt = dataclasses.replace(packet, run=self.run, team=self.team, sender=self.robot,
                                  seq=self.seq, sent_at=time.time(), cell=self.cell(position),
                                  position=position)
        self.seq += 1
        return pkt, encode(pkt)
