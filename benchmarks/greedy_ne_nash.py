"""GreedyNE on the static bench's snapshots: converged, and Nash-stable by the checker?

    .venv/bin/python benchmarks/greedy_ne_nash.py

For each snapshot of `swarm bench static` (`swarm.bench.static.SNAPSHOTS`) and each start
(all idle; the snapshot's previous solution) it runs GreedyNE and KS2 with the bench's 20
rounds and checks the result with the in-package KSS checker at k = 1 (Nash stability for
the team utility, over the whole problem). Prints one line per run; asserts nothing.
"""
from __future__ import annotations

import sys

import numpy as np

from swarm.bench.static import SNAPSHOTS, static_problem
from swarm.coalition.algorithms import solve
from swarm.coalition.kss import is_kss


def main() -> int:
    for seed, step in SNAPSHOTS:
        for start in ("idle", "previous"):
            p, _ = static_problem(False, None, seed, step, start)
            ones = np.ones(p.n_robots, dtype=np.int64)
            for algo in ("greedy_ne", "ks2"):
                r = solve(p, algo, rounds=20, seed=seed)
                print(f"({seed},{step}) {start:8s} {algo:9s} rounds {r.rounds:2d} "
                      f"converged {r.converged!s:5s} nash {is_kss(p, r.assignment, ones)!s:5s} "
                      f"utility {r.utility:.4f} messages {r.messages} wall {r.wall_s:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
