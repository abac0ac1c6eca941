"""The RL baseline's algorithm (docs/rl.md): each robot's task chosen by the shared policy
from its own observation, with no message. This module registers it: the registry loads it
with the built-in algorithms (`swarm.coalition.registry.BUILTIN`).
"""
from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from swarm.coalition.registry import Algorithm, Options, register
from swarm.coalition.result import SolveResult
from swarm.coalition.runner import PlanRobot
from swarm.errors import SwarmError
from swarm.model.problem import CoalitionProblem
from swarm.model.team import TeamUtility

POLICY_ENV = "SWARM_RL_POLICY"  # where an agent finds the policy when none is given


def rl_plan(problem: CoalitionProblem, team: TeamUtility,
            policy: str | Path | None = None) -> tuple[np.ndarray, float]:
    """(every robot's task as the RL policy chooses it, inference seconds); the policy file
    is `policy`, else $SWARM_RL_POLICY, else the shipped one."""
    from swarm.rl.policy import load_policy, plan

    t0 = time.perf_counter()
    try:
        net = load_policy(policy if policy is not None else os.environ.get(POLICY_ENV) or None)
    except (OSError, ValueError, KeyError) as e:
        raise SwarmError(f"cannot load the RL policy: {e}") from None
    return plan(problem, net, team), time.perf_counter() - t0


def rl_robot(problem: CoalitionProblem, index: int, team: TeamUtility, o: Options) -> PlanRobot:
    """An RL robot: the policy's choices (each robot needs only its own, from its own
    observation), executed with no exchange."""
    return PlanRobot(index, rl_plan(problem, team, o.policy)[0])


def _rl_solve(problem: CoalitionProblem, team: TeamUtility, o: Options) -> SolveResult:
    """Each robot's task chosen by the shared policy from its own observation; no exchange,
    no rounds (like HGAN, it needs no message). The JSON adds `inference_s`."""
    assign, think = rl_plan(problem, team, o.policy)
    res = SolveResult("rl", assign, team.rho(assign), 0, 0, 0, True, True, think)
    res.extra["inference_s"] = think
    return res


register(Algorithm(name="rl", help="RL baseline: each robot's task from a shared policy on "
                   "its own observation, no exchange", solve=_rl_solve, robot=rl_robot,
                   family="learned", needs="policy", exchanges=False))


