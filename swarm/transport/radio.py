"""One robot's radio: the interface agents broadcast coalition packets through.

`Radio` is what an agent holds, in-process (`MemoryRadio`, over a `MemoryNetwork`) and as
a process over Zenoh (`swarm.transport.zenoh.ZenohRadio`); one conformance suite
(tests/integration/test_radio_conformance.py) runs against both. Both carry encoded bytes
and share `PacketFilter`, the receiving half: decode, then drop and count what is
malformed, of another run or team, the radio's own echo, or (simulated radio) from a
sender farther than the radio range. `receive()` returns packets ordered by (sender, seq),
so one sender's packets keep their order and an inbox does not depend on arrival timing.
"""
from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Iterable
from typing import Protocol

import numpy as np
from scipy.spatial import cKDTree

from swarm.errors import SwarmError
from swarm.protocol import keys
from swarm.protocol.codec import DropCounter, coal_header, decode, encode
from swarm.protocol.messages import Cell, CoalitionPacket, Point
from swarm.transport.base import Counters
from swarm.transport.memory import MemoryNetwork

# drop reasons a radio adds to the codec's
RADIO_REASONS = ("not_coalition", "foreign_run", "foreign_team", "out_of_range", "overflow")


class TransportError(SwarmError):
    """A transport that cannot start (port in use, router unreachable); one clear line."""


class Radio(Protocol):
    """One robot's radio. Positions in metres.

    counters: packets/messages sent, packets delivered (accepted), packets dropped;
    drops: the dropped ones by reason."""

    counters: Counters
    drops: DropCounter

    @property
    def position(self) -> Point: ...

    def broadcast(self, packet: CoalitionPacket) -> None:
        """Send to every robot of the team in range; the radio stamps the header."""

    def receive(self) -> list[CoalitionPacket]:
        """Packets arrived since the last call, ordered by (sender, seq) (consumed)."""

    def move(self, position: Point) -> None:
        """The robot is now at `position`; later packets are sent and heard from there."""

    def close(self) -> None:
        """Release the radio (idempotent)."""


def as_point(position: Iterable[float]) -> Point:
    """The first two coordinates of `position` as a finite (x, y) float pair, metres."""
    x, y = (float(v) for v in list(position)[:2])
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"position must be finite, got {(x, y)}")
    return (x, y)


class PacketFilter:
    """The receiving half shared by every radio: bytes in, accepted packets out.

    `radio_range` None (or 0) disables the exact range check (team-wide radio, `--radio real`,
    or a MemoryNetwork whose neighbour lists already are the range)."""

    def __init__(self, run: str, team: str, robot: int, radio_range: float | None,
                 counters: Counters, drops: DropCounter) -> None:
        self.run, self.team, self.robot = run, team, robot
        self.radio_range = radio_range or None  # 0 is team-wide, as TeamCfg.comm_range
        self.counters, self.drops = counters, drops
        self.echoes = 0  # own packets heard back (Zenoh delivers them); not drops

    def accept(self, payloads: Iterable[object], here: Point) -> list[CoalitionPacket]:
        out = [p for p in (self.one(data, here) for data in payloads) if p is not None]
        return self.order(out)

    def order(self, packets: list[CoalitionPacket]) -> list[CoalitionPacket]:
        """Accepted packets, counted as delivered, in (sender, seq) order."""
        packets.sort(key=lambda p: (p.sender, p.seq))
        self.counters.delivered += len(packets)
        return packets

    def one(self, data: object, here: Point) -> CoalitionPacket | None:
        """The packet in `data` if it is accepted, else None (counted).

        With a range, the sender's position is read first (`coal_header`): most of what
        the cell keys deliver is out of range, and its chains need not be checked."""
        if self.radio_range is not None:
            head = coal_header(data)
            if head is not None and head[0] == self.run and head[1] == self.team \
                    and head[2] != self.robot \
                    and not math.dist(head[3:], here) <= self.radio_range:
                self.drops.add("out_of_range")
                self.counters.dropped += 1
                return None
        msg = decode(data, self.drops)
        if msg is None:
            self.counters.dropped += 1
            return None
        if isinstance(msg, CoalitionPacket) and msg.sender == self.robot \
                and msg.run == self.run and msg.team == self.team:
            self.echoes += 1
            return None
        reason = self._refusal(msg, here)
        if reason is None:
            assert isinstance(msg, CoalitionPacket)
            return msg
        self.drops.add(reason)
        self.counters.dropped += 1
        return None

    def _refusal(self, msg: object, here: Point) -> str | None:
        if not isinstance(msg, CoalitionPacket):
            return "not_coalition"
        if msg.run != self.run:
            return "foreign_run"
        if msg.team != self.team:
            return "foreign_team"
        if self.radio_range is not None and not math.dist(msg.position, here) <= self.radio_range:
            return "out_of_range"  # written so that a NaN distance is refused too
        return None


class Header:
    """The sending half shared by every radio: stamps run, team, sender, seq, cell and
    position on a packet and encodes it. `cell` None publishes on cell (0, 0)."""

    def __init__(self, run: str, team: str, robot: int, cell: float | None) -> None:
        self.run, self.team = keys.check_name(run, "run id"), keys.check_name(team, "team")
        self.robot, self.cell_side = robot, cell or None  # 0: team-wide, one cell
        self.seq = 0

    def cell(self, position: Point) -> Cell:
        return (0, 0) if self.cell_side is None else keys.cell_of(position, self.cell_side)

    def stamp(self, packet: CoalitionPacket, position: Point) -> tuple[CoalitionPacket, bytes]:
        pkt = dataclasses.replace(packet, run=self.run, team=self.team, sender=self.robot,
                                  seq=self.seq, sent_at=time.time(), cell=self.cell(position),
                                  position=position)
        self.seq += 1
        return pkt, encode(pkt)


class MemoryRadio:
    """A Radio over slot `index` of a shared MemoryNetwork. Round-based: whoever drives
    the rounds calls `hold()` on every radio and then `net.advance()` (`MemoryAir.advance`
    does both). The network's neighbour lists are the range; `on_move` (e.g. `MemoryAir`)
    may rewire them when the robot moves."""

    def __init__(self, net: MemoryNetwork, index: int, *, run: str, team: str, robot: int,
                 position: Iterable[float], radio_range: float | None = None,
                 cell: float | None = None,
                 on_move: Callable[[int, Point], None] | None = None) -> None:
        self.net, self.index = net, index
        self.counters, self.drops = Counters(), DropCounter()
        self._header = Header(run, team, robot, cell if cell is not None else radio_range)
        self._filter = PacketFilter(run, team, robot, radio_range, self.counters, self.drops)
        self._position = as_point(position)
        self._on_move = on_move
        self._held: list[object] = []  # due in an earlier round, not yet received

    @property
    def position(self) -> Point:
        return self._position

    @property
    def run(self) -> str:
        return self._header.run

    @property
    def team(self) -> str:
        return self._header.team

    @property
    def echoes(self) -> int:
        return self._filter.echoes

    def broadcast(self, packet: CoalitionPacket) -> None:
        pkt, data = self._header.stamp(packet, self._position)
        self.net.broadcast(self.index, data, pkt.messages)
        self.counters.packets += 1
        self.counters.messages += pkt.messages

    def receive(self) -> list[CoalitionPacket]:
        self.hold()
        held, self._held = self._held, []
        return self._filter.accept(held, self._position)

    def hold(self) -> None:
        """Keep this round's arrivals for a later `receive` (the network forgets a round's
        inbox when it advances; a radio, like Zenoh's, buffers until read)."""
        self._held.extend(env.payload for env in self.net.inbox(self.index))

    def move(self, position: Iterable[float]) -> None:
        self._position = as_point(position)
        if self._on_move is not None:
            self._on_move(self.index, self._position)

    def close(self) -> None:
        pass


class MemoryAir:
    """The medium MemoryRadios share: one MemoryNetwork whose neighbour lists follow the
    radios' positions -- same run, same team, within `radio_range` metres (None: the
    whole team) -- rewired lazily before the next broadcast after a move or a join."""

    def __init__(self, capacity: int, radio_range: float | None = None, *, seed: int = 0,
                 loss: float = 0.0, max_delay: int = 0, reorder: bool = False) -> None:
        self.net = _RewiredNetwork([() for _ in range(capacity)], self._rewire, seed, loss,
                                   max_delay, reorder)
        self.radio_range = radio_range or None
        self.radios: list[MemoryRadio] = []
        self._dirty = False

    def radio(self, *, run: str, team: str, robot: int,
              position: Iterable[float]) -> MemoryRadio:
        if len(self.radios) >= len(self.net.neighbors):
            raise ValueError(f"MemoryAir is full ({len(self.radios)} radios)")
        r = MemoryRadio(self.net, len(self.radios), run=run, team=team, robot=robot,
                        position=position, cell=self.radio_range, on_move=self._moved)
        self.radios.append(r)
        self._dirty = True
        return r

    def advance(self) -> None:
        """End the round: what was broadcast becomes receivable; nothing unread is lost."""
        for r in self.radios:
            r.hold()
        self.net.advance()

    def _moved(self, index: int, position: Point) -> None:
        self._dirty = True

    def _rewire(self) -> None:
        if not self._dirty:
            return
        self._dirty = False
        nbs: list[list[int]] = [[] for _ in self.net.neighbors]
        groups: dict[tuple[str, str], list[int]] = {}
        for r in self.radios:
            groups.setdefault((r.run, r.team), []).append(r.index)
        for members in groups.values():
            for i, j in self._pairs(members):
                nbs[i].append(j)
                nbs[j].append(i)
        self.net.neighbors = [tuple(sorted(n)) for n in nbs]

    def _pairs(self, members: list[int]) -> list[tuple[int, int]]:
        if self.radio_range is None:
            return [(a, b) for k, a in enumerate(members) for b in members[k + 1:]]
        pos = np.array([self.radios[i].position for i in members]).reshape(-1, 2)
        return [(members[a], members[b])
                for a, b in cKDTree(pos).query_pairs(self.radio_range)]


class _RewiredNetwork(MemoryNetwork):
    """A MemoryNetwork that asks its owner to bring the neighbour lists up to date before
    each broadcast (positions change between rounds)."""

    def __init__(self, neighbors: list[tuple[int, ...]], rewire: Callable[[], None], seed: int,
                 loss: float, max_delay: int, reorder: bool) -> None:
        super().__init__(neighbors, seed=seed, loss=loss, max_delay=max_delay, reorder=reorder)
        self._rewire = rewire

    def broadcast(self, sender: int, payload: object, messages: int) -> None:
        self._rewire()
        super().broadcast(sender, payload, messages)
