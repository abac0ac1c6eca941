"""NAC's K label: the chain budget k* a robot needs on a trigger's problem, in one place.

The training data (`swarm.learn.data`) and the oracles of `swarm bench accel` take it from
here, so both use the same definitions. Two are measured (docs/nac.md says which one the
shipped model learns, and why):

- `chain`: the length of the longest improving chain the robot took part in. The problem
  is solved from the graph's own start by KS-COAL with k = `CHAIN_K` for every robot (so
  no chain is cut short below that length), `rounds` rounds and the episode's chain budget
  per round; whenever a robot adopts an improvement, every robot that the improvement
  moves is credited with the chain's length (the switches it took, relays included). A
  robot in no improvement gets 1, the cheapest budget. The wire carries no chain's root,
  so the length goes to every robot the chain moved, not only to its root: any of them
  rooting it with that budget can find it where the radio lets the chain run from it.
- `counterfactual`: cost-aware. The chain labels, capped at the smallest cap c in 1..3 for
  which KS-COAL with k_i = min(chain_i, c) from the same start keeps the executed team
  utility after `rounds` rounds within `EPSILON` (relative) of the `CHAIN_K` solve's: a
  robot gets a budget above 1 only where the team loses utility without it.

Both are quantised to `K_LEVELS` (1, 2, 3): a label of 4 becomes 3.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarm.coalition.result import SolveResult
from swarm.coalition.runner import run_ks_coal
from swarm.model.problem import CoalitionProblem
from swarm.model.team import TeamUtility

K_LEVELS = (1, 2, 3)
LABELS = ("chain", "counterfactual")
DEFAULT_LABEL = "chain"  # chosen by measurement (docs/nac.md, "Labels and data")
CHAIN_K = 4  # the budget of the labelling solve: chains up to this long are found
EPSILON = 0.005  # the counterfactual's tolerance, relative (swarm bench accel's target)


def quantise_k(k: np.ndarray) -> np.ndarray:
    """A chain length (0: none) -> k* in `K_LEVELS`."""
    return np.clip(np.asarray(k, dtype=np.int64), K_LEVELS[0], K_LEVELS[-1])


@dataclass(frozen=True)
class KLabels:
    """Both labels of one problem from one start, and the `CHAIN_K` solve they come from
    (its assignment is the graph's task label nu*)."""

    chain: np.ndarray  # (R,) in K_LEVELS
    counterfactual: np.ndarray  # (R,) in K_LEVELS
    cap: int  # the counterfactual's cap c
    solve: SolveResult

    def of(self, name: str) -> np.ndarray:
        if name not in LABELS:
            raise ValueError(f"unknown K label {name!r} (one of {', '.join(LABELS)})")
        return self.chain if name == "chain" else self.counterfactual


def chain_lengths(res: SolveResult, k: int = CHAIN_K) -> np.ndarray:
    """Per robot, the longest improving chain it took part in (0: none), from a solve with
    k = `k` for every robot: a chain adopted with `left` switches left took k - left."""
    left = np.asarray(res.extra["raising_left"], dtype=np.int64)
    return np.where(left >= 0, k - left, 0)


def k_labels(problem: CoalitionProblem, team: TeamUtility, start: np.ndarray, *, rounds: int,
             budget: int) -> KLabels:
    """Both K labels of `problem` from `start` (module docstring)."""
    start = np.asarray(start, dtype=np.int64)
    n = problem.n_robots
    full = run_ks_coal(problem, np.full(n, CHAIN_K, dtype=np.int64), rounds, start, team=team,
                       algo=f"ks{CHAIN_K}", budget=budget)
    chain = quantise_k(chain_lengths(full))
    target = executed_at(full, rounds)
    cap, counter = K_LEVELS[-1], chain
    for c in K_LEVELS:
        ks = np.minimum(chain, c)
        if c < K_LEVELS[-1] and not np.array_equal(ks, chain):
            res = run_ks_coal(problem, ks, rounds, start, team=team, algo="ks", budget=budget)
            if executed_at(res, rounds) < (1.0 - EPSILON) * target:
                continue
        cap, counter = c, ks
        break
    return KLabels(chain, counter, cap, full)


def executed_at(res: SolveResult, rounds: int) -> float:
    """The utility the team executes after `rounds` rounds (held after a converged run)."""
    h = res.history
    if not h:
        return res.utility
    return float(h[min(rounds, len(h)) - 1]["utility"])


__all__ = [
    "CHAIN_K",
    "DEFAULT_LABEL",
    "EPSILON",
    "K_LEVELS",
    "LABELS",
    "KLabels",
    "chain_lengths",
    "executed_at",
    "k_labels",
    "quantise_k",
]
