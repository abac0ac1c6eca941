"""A robot's observation of its capable tasks, from the coalition problem it holds.

The same function serves the PettingZoo environment (swarm.env) in training and the
policy at run time (swarm.rl.policy), so a trained policy sees in `swarm solve`, `swarm
sim` and an agent process exactly what it saw in training. Everything in it comes from the
robot's problem, the team knowledge every robot holds at a trigger (its previous executed
assignment included): like HGAN, the policy needs no message.

Layout, float32, `OBS_ROBOT + slots * OBS_SLOT` per robot:

- robot part: is SCOUT, speed (m/s / 10), x and y over the workspace side;
- per slot s < slots, the robot's s-th capable task in the problem's order, zero-padded:
  present, the robot alone on the task f({i}), its marginal on the task's coalition of the
  previous assignment f(C + i) - f(C - i), whether it is on that task now, and the task's
  kind (one-hot over `KINDS`, unknown kinds as "other"). Utilities are in the units of f.
"""
from __future__ import annotations

import numpy as np

from swarm.model.problem import CoalitionProblem
from swarm.model.team import TeamUtility

KINDS = ("explore", "capture_time", "capture", "defend", "other")
OBS_ROBOT = 4  # is SCOUT, speed, x, y
OBS_SLOT = 4 + len(KINDS)  # present, alone, marginal, on it, kind one-hot


def obs_size(slots: int) -> int:
    return OBS_ROBOT + slots * OBS_SLOT


def observe(problem: CoalitionProblem, team: TeamUtility, slots: int,
            side: float) -> np.ndarray:
    """(n_robots, obs_size(slots)) observations, row k robot k of `problem` (module
    docstring); tasks beyond a robot's first `slots` are not seen."""
    out = np.zeros((problem.n_robots, obs_size(slots)), dtype=np.float32)
    coalitions = team.coalitions(problem.initial)
    table = problem.table
    for k, r in enumerate(problem.robots):
        o = out[k]
        o[:OBS_ROBOT] = (float(r.team == "scout"), _finite(table.speed[k]) / 10.0,
                         _finite(table.pos[k, 0]) / side, _finite(table.pos[k, 1]) / side)
        for s, m in enumerate(r.tasks[:slots]):
            base = OBS_ROBOT + s * OBS_SLOT
            c = set(coalitions[m])
            with_i = tuple(sorted(c | {k}))
            without = tuple(sorted(c - {k}))
            o[base] = 1.0
            o[base + 1] = team.f(m, (k,))
            o[base + 2] = team.f(m, with_i) - (team.f(m, without) if without else 0.0)
            o[base + 3] = float(problem.initial[k] == m)
            kind = problem.tasks[m].kind
            o[base + 4 + (KINDS.index(kind) if kind in KINDS else len(KINDS) - 1)] = 1.0
    return out


def valid_actions(obs: np.ndarray, slots: int) -> np.ndarray:
    """(n, 1 + slots) bool: idle (action 0) always, slot action s + 1 where slot s is present."""
    obs = np.asarray(obs).reshape(-1, obs_size(slots))
    present = obs[:, OBS_ROBOT::OBS_SLOT][:, :slots] > 0.5
    return np.concatenate([np.ones((len(obs), 1), dtype=bool), present], axis=1)


def _finite(x: float) -> float:
    return float(x) if np.isfinite(x) else 0.0


__all__ = ["KINDS", "OBS_ROBOT", "OBS_SLOT", "obs_size", "observe", "valid_actions"]
