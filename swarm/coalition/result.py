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

    @property
    def best_held(self) -> float:
        """The highest utility any robot holds as its best at the end (the anytime figure:
        it never falls from round to round); `utility` is what the team executes, each robot
        its own task from its own best, which can be lower while robots disagree. Equal
        once they agree; `utility` for a method without rounds."""
        if self.history and "best" in self.history[-1]:
            return max(float(self.history[-1]["best"]), self.utility)
        return self.utility

    def to_json(self, problem: CoalitionProblem, with_history: bool = False) -> dict[str, Any]:
        out: dict[str, Any] = {
            "algo": self.algo,
            "assignment": {str(k): v for k, v in problem.assignment_to_ids(self.assignment).items()},
            "utility": self.utility, "best_held": self.best_held,
            "messages": self.messages, "packets": self.packets,
            "rounds": self.rounds, "converged": self.converged, "consensus": self.consensus,
            "wall_s": round(self.wall_s, 6),
        }
        out.update(self.extra)
        if with_history:
            out["history"] = self.history
        return out
