"""Where GreedyNE's arbiters sit: `ArbiterPlan`, the same on every robot."""
from __future__ import annotations

import dataclasses
from collections import defaultdict
from collections.abc import Collection

import numpy as np

from swarm.coalition.greedy_ne.records import (
    MODES,
    Decision,
    Part,
)
from swarm.coalition.routing import Topology
from swarm.model.problem import CoalitionProblem


class ArbiterPlan:
    """Who arbitrates each task and how far its word travels. Derived from what every robot
    holds (the capable sets and the routing layer's hop distances), so every robot would
    compute the same plan; it is built once and shared, as the routing table is.

    A task's *part* is the task within one radio component. "cluster": parts of one
    component linked (transitively) by a robot capable of both form a cluster, held by the
    robot of the component nearest, in the worst case, to the robots capable of its tasks
    (ties: lowest index). "task": each part alone, largest capable set first, at its own
    best spot, or at an arbiter already placed there that shares robots with it. `reach`
    (>= 1) is the most hops from a part's arbiter to a robot capable of it: a record from
    the arbiter reaches them all within that many rounds. `audience[a]` are the robots
    capable of one of arbiter a's tasks, `owned[a]` those all of whose tasks a holds, and
    `relays[(a, m)]` the robots on a shortest path from a to a robot capable of task m
    beyond them: a relay forwards of a decision only the entries that matter beyond it
    (`Decision.beyond`)."""

    def __init__(self, problem: CoalitionProblem, topo: Topology, mode: str = "cluster") -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        self.topo = topo
        self.owner: dict[Part, int] = {}
        self.reach: dict[Part, int] = {}
        self.parts: dict[int, list[Part]] = defaultdict(list)
        comps = problem.components
        d = topo.dist
        capable: dict[Part, frozenset[int]] = {}
        for m in range(problem.n_tasks):
            cap = np.flatnonzero(problem.capable[:, m])
            for c in sorted(set(comps[cap].tolist())):
                capable[(m, int(c))] = frozenset(cap[comps[cap] == c].tolist())
        crowd: dict[int, set[int]] = defaultdict(set)  # arbiter -> robots capable of its tasks

        def place(keys: list[Part], a: int) -> None:
            for key in keys:
                self.owner[key] = a
                self.reach[key] = max(1, int(d[a, sorted(capable[key])].max()))
                self.parts[a].append(key)
                crowd[a].update(capable[key])

        def spots(key: Part, who: frozenset[int]) -> tuple[np.ndarray, np.ndarray]:
            pool = np.flatnonzero(comps == key[1])
            return pool, d[np.ix_(pool, np.array(sorted(who), dtype=np.int64))].max(axis=1)

        if mode == "cluster":
            for keys in _clusters(capable):
                pool, ecc = spots(keys[0], frozenset().union(*(capable[k] for k in keys)))
                place(keys, int(pool[int(np.argmin(ecc))]))
        else:
            for key in sorted(capable, key=lambda k: (-len(capable[k]), k)):
                pool, ecc = spots(key, capable[key])
                best = ecc.min()
                at = dict(zip(pool.tolist(), ecc.tolist()))
                hosts = [a for a in crowd if at.get(a) == best and crowd[a] & capable[key]]
                a = (min(hosts, key=lambda h: (-len(crowd[h] & capable[key]), h)) if hosts
                     else int(pool[int(np.argmin(ecc))]))
                place([key], a)
        self.owned: dict[int, frozenset[int]] = defaultdict(frozenset)
        for i, robot in enumerate(problem.robots):
            owners = {self.owner[(m, int(comps[i]))] for m in robot.tasks}
            if len(owners) == 1:
                (a,) = owners
                self.owned[a] = self.owned[a] | {i}
        self.audience: dict[int, frozenset[int]] = {a: frozenset(w) for a, w in crowd.items()}
        self.relays: dict[tuple[int, int], frozenset[int]] = {}  # (arbiter, task) -> relays
        for key, a in self.owner.items():
            self.relays[(a, key[0])] = self._beyond(a, capable[key])

    def relayed(self, decision: Decision, via: int) -> Decision | None:
        """The entries of `decision` that `via` relays: switches of a task with capable
        robots beyond it on a shortest path from the arbiter, answers to a robot beyond it
        (None: nothing). Every robot on such a path relays them, so the first copy a robot
        gets has all it needs."""
        a = decision.arbiter

        def switch(old: int, new: int) -> bool:
            return any(via in self.relays.get((a, m), ()) for m in (old, new))

        def answer(robot: int) -> bool:
            return self.toward(a, via, robot)

        out = dataclasses.replace(
            decision, admitted=tuple(e for e in decision.admitted if switch(e[1], e[2])),
            denied=tuple(e for e in decision.denied if answer(e[0])),
            granted=tuple(e for e in decision.granted if answer(e[0])),
            committed=tuple(e for e in decision.committed if switch(e[1], e[2])))
        return out if out.admitted or out.denied or out.granted or out.committed else None

    def _beyond(self, a: int, targets: Collection[int]) -> frozenset[int]:
        """The robots other than a on a shortest path from a to one of `targets` beyond
        them: those that relay a record from a meant for the targets."""
        d = self.topo.dist
        aim = np.array(sorted(targets), dtype=np.int64)
        pool = np.flatnonzero(d[a] >= 0)
        da, reach = d[a, pool], d[a, aim]
        on = ((reach[None, :] > da[:, None])
              & (da[:, None] + d[np.ix_(pool, aim)] == reach[None, :])).any(axis=1)
        return frozenset(pool[on].tolist()) - {a}

    def toward(self, a: int, via: int, robot: int) -> bool:
        """Whether `via` lies on a shortest path from a to `robot`, short of it."""
        d = self.topo.dist
        return bool(d[a, robot] > d[a, via] >= 0 and d[a, via] + d[via, robot] == d[a, robot])

    def next_hop(self, src: int, dst: int) -> int:
        return self.topo.next_hop(src, dst)

    def hops(self, src: int, dst: int) -> int:
        return int(self.topo.dist[src, dst])


def _clusters(capable: dict[Part, frozenset[int]]) -> list[list[Part]]:
    """Parts of one component linked, transitively, by a robot capable of both."""
    keys = sorted(capable)
    root = {k: k for k in keys}

    def find(k: Part) -> Part:
        while root[k] != k:
            root[k] = root[root[k]]
            k = root[k]
        return k

    seen: dict[tuple[int, int], Part] = {}  # (robot, component) -> a part it is capable of
    for k in keys:
        for i in capable[k]:
            other = seen.setdefault((i, k[1]), k)
            root[find(other)] = find(k)
    groups: dict[Part, list[Part]] = defaultdict(list)
    for k in keys:
        groups[find(k)].append(k)
    return sorted(groups.values())
