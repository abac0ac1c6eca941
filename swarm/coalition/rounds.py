"""The synchronous round every distributed algorithm runs, and the stop test of KS-COAL.

One definition for every runner: the in-process drivers (`run_ks_coal`, GreedyNE,
FastMaxSum) call `exchange_round` over a `MemoryNetwork`; the world server's lockstep
clock (world_server/) calls each round over Zenoh and applies the same `settled` test to
the agents' answers. docs/ks_coal.md says why the test certifies K-serial stability.
"""
from __future__ import annotations

from collections.abc import Callable, Collection, Mapping, Sequence
from typing import Any

from swarm.model.problem import CoalitionProblem
from swarm.transport.memory import MemoryNetwork


def exchange_round(robots: Sequence[Any], net: MemoryNetwork,
                   count: Callable[[Any], int]) -> bool:
    """One synchronous round: each robot reads its radio, steps and broadcasts what it has
    to say (`count` gives the algorithm messages in a packet); True if anyone spoke."""
    sent = False
    for rb, radio in zip(robots, net.radios()):
        pkt = rb.step(radio.receive())
        if pkt is not None:
            sent = True
            radio.broadcast(pkt, count(pkt))
    net.advance()
    return sent


def quiet(idle: bool, neighbours: Collection[int], senders: Collection[int]) -> bool:
    """Whether a robot's next round is a no-op: it ended the last one idle (nothing to send
    or extend) and none of its radio neighbours sent in it, so its inbox is empty. For an
    algorithm whose entry says `quiet_when_idle` (KS-COAL: `KsCoalRobot.idle`), its step
    then returns None and changes nothing but its round count; the lockstep clock does not
    wait for its answer, which would repeat its last (docs/runtime.md)."""
    return idle and not any(n in senders for n in neighbours)


def islands_agree(problem: CoalitionProblem, keys: Mapping[int, int]) -> bool:
    """Robots (problem index -> fingerprint of its best) agree within each radio component.

    Robots that no radio path connects cannot agree; each component reaches its own
    consensus (the paper assumes a connected graph; docs/ks_coal.md)."""
    seen: dict[int, int] = {}
    comps = problem.components
    for i, key in keys.items():
        if seen.setdefault(int(comps[i]), key) != key:
            return False
    return True


def settled(problem: CoalitionProblem, keys: Mapping[int, int], all_idle: bool,
            in_flight: int) -> bool:
    """KS-COAL has converged (no faults): every robot holds the same best as its component,
    has nothing left to extend or send (`all_idle`), and no packet is on its way, so every
    chain rooted on that best has been extended to its budget."""
    return all_idle and in_flight == 0 and islands_agree(problem, keys)
