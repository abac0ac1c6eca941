"""The in-memory medium: per-round delivery to communication neighbours only.

`MemoryNetwork` holds every robot's radio (`radio(i)`, a `Radio`); whoever drives the rounds
calls `advance()` at the end of each. Round-synchronous and deterministic by default. With
`loss`, `max_delay` and `reorder` it drops, delays (by up to max_delay extra rounds) and
shuffles packets from a seeded generator, so tests can show an algorithm is
asynchronous-safe. Payloads travel as Python objects (nothing is encoded) and a packet no
robot read stays in its inbox until read, as a real radio buffers it.
"""
from __future__ import annotations

from collections import defaultdict, deque
from collections.abc import Collection, Iterable, Sequence
from typing import Any

import numpy as np

from swarm.protocol.codec import DropCounter
from swarm.protocol.messages import Point
from swarm.transport.base import Counters, Envelope
from swarm.transport.packets import as_point


class MemoryNetwork:
    def __init__(self, neighbours: Sequence[Sequence[int]], seed: int = 0, loss: float = 0.0,
                 max_delay: int = 0, reorder: bool = False) -> None:
        if not 0.0 <= loss < 1.0:
            raise ValueError(f"loss must be in [0, 1), got {loss}")
        self.neighbours = [tuple(n) for n in neighbours]
        self.loss = loss
        self.max_delay = max_delay
        self.reorder = reorder
        self.rng = np.random.default_rng(seed)
        self.counters = Counters()
        self.round = 0
        self._outgoing: list[tuple[int, Envelope]] = []
        self._due: dict[int, dict[int, list[Envelope]]] = defaultdict(lambda: defaultdict(list))
        self._radios: dict[int, MemoryRadio] = {}

    def radio(self, index: int) -> MemoryRadio:
        """Robot `index`'s radio on this network (one per index)."""
        if not 0 <= index < len(self.neighbours):
            raise ValueError(f"no robot {index} on a network of {len(self.neighbours)}")
        if index not in self._radios:
            self._radios[index] = MemoryRadio(self, index)
        return self._radios[index]

    def radios(self) -> list[MemoryRadio]:
        return [self.radio(i) for i in range(len(self.neighbours))]

    def set_faults(self, loss: float = 0.0, max_delay: int = 0, reorder: bool = False) -> None:
        """Change the fault model from the next round on (e.g. losses stop)."""
        self.loss, self.max_delay, self.reorder = loss, max_delay, reorder

    def broadcast(self, sender: int, payload: Any, messages: int) -> None:
        env = Envelope(sender, payload, messages, self.round)
        nbs = self.neighbours[sender]
        for nb in nbs:
            self._outgoing.append((nb, env))
        self.counters.sent(len(nbs), messages)

    def advance(self) -> None:
        """End the round: what was broadcast becomes deliverable next round (or later, or
        never, under faults); what nobody read this round stays for its receiver."""
        faulty = self.loss > 0.0 or self.max_delay > 0
        for nb, env in self._outgoing:
            if faulty and self.loss > 0.0 and self.rng.random() < self.loss:
                self.counters.dropped += 1
                continue
            delay = int(self.rng.integers(0, self.max_delay + 1)) if self.max_delay else 0
            self._due[self.round + 1 + delay][nb].append(env)
        self._outgoing = []
        unread = self._due.pop(self.round, None)
        self.round += 1
        for nb, box in (unread or {}).items():
            if box:
                self._due[self.round][nb][:0] = box

    def inbox(self, receiver: int) -> list[Envelope]:
        """Packets due to `receiver` in the current round (consumed)."""
        box = self._due.get(self.round, {}).pop(receiver, [])
        if self.reorder and len(box) > 1:
            box = [box[i] for i in self.rng.permutation(len(box))]
        self.counters.delivered += len(box)
        return box

    def pending(self, receiver: int) -> bool:
        return bool(self._due.get(self.round, {}).get(receiver))

    def in_flight_to(self, receivers: Collection[int]) -> int:
        """Packets queued for any of `receivers` and not yet delivered."""
        want = set(receivers)
        return sum(nb in want for nb, _ in self._outgoing) + sum(
            len(box) for due in self._due.values() for nb, box in due.items() if nb in want)

    def in_flight(self) -> int:
        """Packets queued and not yet delivered."""
        return len(self._outgoing) + sum(len(b) for r in self._due.values() for b in r.values())


class MemoryRadio:
    """Slot `index` of a MemoryNetwork as a `Radio`. The network's neighbour lists are the
    radio graph (`reach` rewires this robot's); positions are recorded, not checked."""

    def __init__(self, net: MemoryNetwork, index: int) -> None:
        self.net, self.index = net, index
        self.counters, self.drops = Counters(), DropCounter()
        self._position: Point = (0.0, 0.0)
        self._latencies: deque[float] = deque()

    @property
    def position(self) -> Point:
        return self._position

    @property
    def latencies(self) -> Collection[float]:
        return self._latencies

    def broadcast(self, payload: Any, messages: int) -> None:
        self.counters.sent(len(self.net.neighbours[self.index]), messages)
        self.net.broadcast(self.index, payload, messages)

    def receive(self) -> list[Envelope]:
        box = self.net.inbox(self.index)
        self.counters.delivered += len(box)
        return box

    def wait(self, timeout: float) -> bool:
        return self.net.pending(self.index)

    def move(self, position: Iterable[float]) -> None:
        self._position = as_point(position)

    def reach(self, neighbours: Collection[int]) -> None:
        self.net.neighbours[self.index] = tuple(sorted(int(n) for n in neighbours))

    def sync(self, timeout: float = 2.0) -> bool:
        return True

    def close(self) -> None:
        pass
