"""GreedyNE's packets on the wire: a `GnePacket` as `GneWirePacket` and back."""
from __future__ import annotations

from typing import Any

import numpy as np

from swarm.coalition.greedy_ne.records import (
    Confirm,
    Decision,
    Entry,
    GnePacket,
    Record,
    Request,
)
from swarm.coalition.registry import Wire
from swarm.protocol.messages import (
    GneWirePacket,
    WireConfirm,
    WireDecision,
    WireRequest,
)


def to_wire(pkt: GnePacket, *, step: int, trigger: int, round: int) -> GneWirePacket:
    """A GnePacket as the radio carries it between agents (the header left blank for the
    radio to stamp); `from_wire` gives it back equal."""
    kinds: list[int] = []
    requests: list[WireRequest] = []
    confirms: list[WireConfirm] = []
    decisions: list[WireDecision] = []
    for rec in pkt.records:
        if isinstance(rec, Request):
            kinds.append(0)
            requests.append((rec.robot, rec.old, rec.new, float(rec.gain),
                             float(rec.floor) if np.isfinite(rec.floor) else None,
                             rec.exec_round, rec.seq, rec.to, rec.via))
        elif isinstance(rec, Confirm):
            kinds.append(1)
            confirms.append((rec.robot, rec.seq, rec.old, rec.new, rec.exec_round,
                             bool(rec.committed), rec.to, rec.via))
        else:
            kinds.append(2)
            decisions.append((rec.arbiter, rec.round, _entries(rec.admitted),
                              tuple((int(a), int(b)) for a, b in rec.denied),
                              tuple((int(a), int(b), float(c)) for a, b, c in rec.granted),
                              _entries(rec.committed)))
    return GneWirePacket(step=step, trigger=trigger, round=round, kinds=tuple(kinds),
                        requests=tuple(requests), confirms=tuple(confirms),
                        decisions=tuple(decisions), size=pkt.size)


def from_wire(msg: GneWirePacket) -> GnePacket:
    """The GnePacket a GneWirePacket carries (what `GreedyNeRobot.step` reads)."""
    queues = ([Request(*r[:4], -np.inf if r[4] is None else r[4], *r[5:])
               for r in msg.requests],
              [Confirm(*c) for c in msg.confirms],
              [Decision(d[0], d[1], _entries(d[2]), tuple(d[3]), tuple(d[4]), _entries(d[5]))
               for d in msg.decisions])
    taken = [0, 0, 0]
    records: list[Record] = []
    for k in msg.kinds:
        records.append(queues[k][taken[k]])
        taken[k] += 1
    return GnePacket(tuple(records))


# how GreedyNE's packets cross a process boundary (swarm.coalition.registry)
GNE_WIRE = Wire(packet=GneWirePacket, to_wire=to_wire, from_wire=from_wire,
                messages=lambda pkt: pkt.size)


def _entries(entries: tuple[Any, ...]) -> tuple[Entry, ...]:
    return tuple((int(a), int(b), int(c), int(d)) for a, b, c, d in entries)
