"""The result every coalition algorithm returns, and its JSON form (docs/ks_coal.md)."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from swarm.model.problem import CoalitionProblem


@dataclass
class SolveResult:
    algo: str
    assignment: np.ndarray  # each robot's own task (task index or IDLE), as it would act
    utility: float  # rho of `assignment`
    messages: int
    packets: int
    rounds: int
    converged: bool
    consensus: bool  # every robot holds the same best assignment
    wall_s: float
    history: list[dict[str, float]] = field(default_factory=list)  # per round: anytime curve
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self, problem: CoalitionProblem, with_history: bool = False) -> dict[str, Any]:
        out: dict[str, Any] = {
            "algo": self.algo,
            "assignment": {str(k): v for k, v in problem.assignment_to_ids(self.assignment).items()},
            "utility": self.utility, "messages": self.messages, "packets": self.packets,
            "rounds": self.rounds, "converged": self.converged, "consensus": self.consensus,
            "wall_s": round(self.wall_s, 6),
        }
        out.update(self.extra)
        if with_history:
            out["history"] = self.history
        return out
