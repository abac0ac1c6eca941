"""Hop distances and shortest-path next hops on the communication graph.

The baselines use what a link-state routing layer (e.g. OLSR) gives every robot: the hop
distance between any two robots and the next hop towards one that is not a neighbour.
KS-COAL's robots hold the same graph (`problem.neighbours`); the routing layer's own traffic
is not counted, as neighbour discovery is not for KS-COAL (docs/baselines.md). What the
algorithms send over it goes through their radios and is counted there.
"""
from __future__ import annotations

from collections.abc import Sequence
from functools import cached_property

import numpy as np

UNREACHABLE = -1


class Topology:
    """All-pairs hop distances of a communication graph (robot index -> neighbours)."""

    def __init__(self, neighbours: Sequence[Sequence[int]]) -> None:
        self.neighbours = [tuple(sorted(n)) for n in neighbours]

    @cached_property
    def dist(self) -> np.ndarray:
        """(N, N) int64 hops; UNREACHABLE between components."""
        # scipy here, not at the top: half a second of a process's start-up
        from scipy.sparse import csr_matrix
        from scipy.sparse.csgraph import shortest_path
        n = len(self.neighbours)
        rows = [i for i, ns in enumerate(self.neighbours) for _ in ns]
        cols = [j for ns in self.neighbours for j in ns]
        graph = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
        d = shortest_path(graph, unweighted=True, directed=False)
        return np.where(np.isfinite(d), d, UNREACHABLE).astype(np.int64)

    def next_hop(self, src: int, dst: int) -> int:
        """The lowest-index neighbour of `src` one hop closer to `dst` (reachable, != src)."""
        d = self.dist[dst]
        if d[src] <= 0:
            raise ValueError(f"no route from robot {src} to robot {dst}")
        return next(nb for nb in self.neighbours[src] if d[nb] == d[src] - 1)
