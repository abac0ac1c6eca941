"""The K head's decision thresholds, picked on what they cost downstream (docs/nac.md).

HGAN-K gives each robot a real number; a robot gets k = 2 from threshold t2 on and k = 3
from t3 on. Which thresholds are best is not a property of the labels but of the solves
they lead to, so they are chosen on triggers of held-out episodes (seeds that neither the
training data, nor `swarm bench accel`, nor the dynamic tables use), replayed as
`swarm bench accel` replays them: every candidate runs KS-COAL from NAC's start (the
better of nu0 and the previous solution) with the k_i its thresholds give, and the one
that reaches within `TARGET` of the best any candidate reached in the fewest rounds on
average wins; among candidates within `ROUND_SLACK` rounds of it, the one with the fewest
messages. The candidates put a share of the robots, by the head's output, at k >= 2 and
k = 3 (`SHARES`); a share of 0 at k >= 2 is "k = 1 for every robot", so the head has to
beat that to be given any budget above 1.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from swarm.coalition.runner import run_ks_coal
from swarm.config import ScenarioCfg
from swarm.model.team import TeamUtility
from swarm.nac.algorithms import better_start
from swarm.nac.infer import NacModel, plan_with_outputs

SEEDS = (30,)  # held out: training 100-109, accel 20-23, the label choice 31, the tables 0-9
TRIGGERS = 60  # per seed, spread evenly over its episode
ROUNDS = 20
TARGET = 0.995
ROUND_SLACK = 0.25  # mean rounds within which candidates count as equally fast
NEVER = 1e9  # a threshold no output reaches
# (share of robots at k >= 2, share at k = 3)
SHARES = ((0.0, 0.0), (0.05, 0.0), (0.1, 0.0), (0.2, 0.0), (0.3, 0.0), (0.5, 0.0),
          (0.1, 0.02), (0.2, 0.05), (0.3, 0.1))


def candidates(raw: np.ndarray) -> list[tuple[float, float]]:
    """(t2, t3) per entry of `SHARES`, as quantiles of the head's outputs `raw`."""
    def cut(share: float) -> float:
        return NEVER if share <= 0 or len(raw) == 0 else float(np.quantile(raw, 1.0 - share))
    return [(cut(a), max(cut(a), cut(b))) for a, b in SHARES]


def tune_thresholds(model: NacModel, cfg: ScenarioCfg, seeds: Sequence[int] = SEEDS,
                    triggers: int = TRIGGERS, rounds: int = ROUNDS) -> dict[str, Any]:
    """The chosen (t2, t3) and every candidate's figures (module docstring)."""
    from swarm.bench.accel import curves, reach_round, triggers_of

    problems = []
    for seed in seeds:
        found = triggers_of(cfg, seed, None)
        every = max(1, len(found) // max(triggers, 1))
        problems += [p for _, p in found[::every][:triggers]]
    raws = []
    starts = []
    for problem in problems:
        team = TeamUtility(problem)
        _, nu0, raw = plan_with_outputs(problem, model, team)
        raws.append(raw)
        starts.append(better_start(team, problem.initial, nu0))
    cands = candidates(np.concatenate(raws) if raws else np.zeros(0))
    budget = cfg.coordination.chains_per_round
    executed = np.zeros((len(cands), len(problems), rounds + 1))
    messages = np.zeros((len(cands), len(problems), rounds + 1))
    for j, problem in enumerate(problems):
        team = TeamUtility(problem)
        first = team.rho(starts[j])
        for c, t in enumerate(cands):
            res = run_ks_coal(problem, model.k_levels(raws[j], t), rounds, starts[j], team=team,
                              algo="nac", budget=budget)
            curve = curves(res, first, rounds)
            executed[c, j], messages[c, j] = curve["executed"], curve["messages"]
    best = np.maximum(executed.max(axis=(0, 2)), 1e-12)
    reach = reach_round(executed, best, TARGET)  # (C, T)
    sent = np.take_along_axis(messages, np.minimum(reach, rounds)[..., None], axis=2)[..., 0]
    mean_rounds = reach.mean(axis=1) if len(problems) else np.zeros(len(cands))
    mean_messages = sent.mean(axis=1) if len(problems) else np.zeros(len(cands))
    fast = np.flatnonzero(mean_rounds <= mean_rounds.min() + ROUND_SLACK)
    pick = int(fast[np.argmin(mean_messages[fast])])
    table = [{"shares": list(SHARES[c]), "thresholds": list(cands[c]),
              "rounds_to_reach_mean": float(mean_rounds[c]),
              "messages_to_reach_mean": float(mean_messages[c]),
              "reached": float(np.mean(reach[c] <= rounds)) if len(problems) else 0.0,
              **{f"executed@{r}": float(np.mean(executed[c, :, r] / best))
                 for r in (2, 5, 10) if r <= rounds}}
             for c in range(len(cands))]
    return {"k_thresholds": list(cands[pick]), "shares": list(SHARES[pick]),
            "seeds": list(seeds), "triggers": len(problems), "rounds": rounds,
            "target": TARGET, "candidates": table}


__all__ = ["SEEDS", "SHARES", "TRIGGERS", "candidates", "tune_thresholds"]
