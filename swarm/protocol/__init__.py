"""Wire protocol of the swarm: messages (`messages`), the msgpack codec (`codec`) and the
Zenoh key expressions (`keys`), each defined once (docs/conventions.md; docs/protocol.md).

No zenoh here: the protocol is pure data, so tests and the in-memory radio use it too.
"""
from __future__ import annotations

from swarm.protocol.codec import DROPS, MAX_SIZE, SCHEMA, DropCounter, decode, encode
from swarm.protocol.messages import (
    EpisodeEnd,
    KsWirePacket,
    Message,
    RoundDone,
    RoundGo,
    TeamView,
    VelocityCommand,
    WorldInfo,
    WorldState,
)

__all__ = [
    "DROPS",
    "MAX_SIZE",
    "SCHEMA",
    "DropCounter",
    "EpisodeEnd",
    "KsWirePacket",
    "Message",
    "RoundDone",
    "RoundGo",
    "TeamView",
    "VelocityCommand",
    "WorldInfo",
    "WorldState",
    "decode",
    "encode",
]
