"""The synchronous round every distributed algorithm runs, and the stop test of KS-COAL.

One definition for every runner: the in-process drivers (`run_ks_coal`, GreedyNE,
FastMaxSum) call `exchange_round` over a `MemoryNetwork`; the world server's lockstep
clock (world_server/) calls each round over Zenoh and applies the same `settled` test to
the agents' answers. docs/ks_coal.md says why the test certifies K-serial stability.
"""
from __future__ import annotations

from collections.abc import Callable, Collection, Mapping, Sequence
from typing import Any

import numpy as np

from swarm.model.problem import CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.transport.memory import MemoryNetwork

# below the start: lower by more than this share of |rho(start)| (at least 1)
BELOW = 1e-12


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


def island_facts(problem: CoalitionProblem, start: np.ndarray, assign: np.ndarray,
                 team: TeamUtility, converged: Sequence[bool] | None = None) -> dict[str, Any]:
    """What a result says of its radio islands (components of the radio graph):

    - `islands`: how many there are;
    - `islands_share_tasks`: whether robots of two islands can do one task; each island's
      best then holds the other's robots where it last knew them, and the guarantee holds
      within an island against that view only (docs/ks_coal.md);
    - `below_start`: whether the executed assignment's rho is below the start's (what
      islands sharing a task can do, each leaving a task to the other);
    - `island_converged`: where given, per island (ordered by its lowest robot index),
      whether it settled on its own (KS-COAL's runner)."""
    groups = island_groups(problem)
    seen: set[int] = set()
    shares = False
    for group in groups:
        tasks = {m for i in group for m in problem.robots[i].tasks}
        shares = shares or bool(tasks & seen)
        seen |= tasks
    before, after = team.rho(start), team.rho(assign)
    out: dict[str, Any] = {"islands": len(groups), "islands_share_tasks": shares,
                           "below_start": after < before - BELOW * max(1.0, abs(before))}
    if converged is not None:
        out["island_converged"] = [bool(x) for x in converged]
    return out


def island_groups(problem: CoalitionProblem) -> list[list[int]]:
    """The robots of each radio island, islands by their lowest robot index."""
    groups: dict[int, list[int]] = {}
    for i, c in enumerate(problem.components.tolist()):
        groups.setdefault(c, []).append(i)
    return list(groups.values())


def settled(problem: CoalitionProblem, keys: Mapping[int, int], all_idle: bool,
            in_flight: int) -> bool:
    """KS-COAL has converged (no faults): every robot holds the same best as its component,
    has nothing left to extend or send (`all_idle`), and no packet is on its way, so every
    chain rooted on that best has been extended to its budget."""
    return all_idle and in_flight == 0 and islands_agree(problem, keys)
