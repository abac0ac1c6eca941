"""The NAC family's algorithms (docs/nac.md): NAC, NACK, NACInit and HGAN, each the network's
start (`nac_start`), then KS-COAL from it, or the start as it is (HGAN). This module
registers them: the registry loads it with the built-in algorithms
(`swarm.coalition.registry.BUILTIN`). Numpy only: the network runs in `swarm.nac.infer`.
"""
from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from swarm.coalition.chains import BaseCache
from swarm.coalition.ks_coal import KS_WIRE, KsCoalRobot
from swarm.coalition.registry import Algorithm, Options, Robot, register
from swarm.coalition.result import SolveResult
from swarm.coalition.runner import RANDOM_K, PlanRobot, run_ks_coal
from swarm.errors import SwarmError
from swarm.model.problem import CoalitionProblem
from swarm.model.team import TeamUtility

# NAC's chain budget, the same for every robot (the K head's k_i did not beat it from the
# same start, docs/nac.md, "The chain budget", so NAC does not run the head): chains start
# at NAC_K_START switches on each new best and grow by one each round the robot ends quiet,
# up to NAC_K, the k that the converged result is serial stable for (KsCoalRobot's k_start)
NAC_K = 2
NAC_K_START = 1
# where a NAC agent finds its model when none is given: every agent must hold the same file
MODEL_ENV = "SWARM_NAC_MODEL"


@dataclass(frozen=True)
class NacVariant:
    """What a NAC-family method takes from the network (docs/nac.md):

    - `start`: "better" (the better of the network's nu_0 and the previous solution),
      "previous" (the previous solution) or "network" (nu_0);
    - `budgets`: "nac" (`NAC_K` for every robot), "head" (the K head's k_i) or "random"
      (Random-K's);
    - `grows`: chains start at `NAC_K_START` switches on each new best and grow to k_i;
    - `one_shot`: nu_0 is executed as it is, with no exchange (HGAN).
    """

    start: str
    budgets: str
    grows: bool = False
    one_shot: bool = False

    @property
    def takes_k(self) -> bool:
        """Whether `--k` means something here: the budgets of NAC and NACK."""
        return self.budgets in ("nac", "head") and not self.one_shot

    def k_start(self, ks: np.ndarray) -> int | None:
        """The budget chains start at on each new best (None: the full k_i at once)."""
        return min(NAC_K_START, int(ks.min(initial=NAC_K_START))) if self.grows else None


NAC = NacVariant(start="better", budgets="nac", grows=True)
NACK = NacVariant(start="previous", budgets="head")
NACINIT = NacVariant(start="network", budgets="random")
HGAN = NacVariant(start="network", budgets="nac", one_shot=True)


def nac_start(problem: CoalitionProblem, variant: NacVariant, k: int | None, seed: int,
              team: TeamUtility, model: str | Path | None = None,
              initial: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                           float]:
    """(k_i, start, the network's nu_0, inference seconds) of a NAC-family run (`variant`);
    `initial` is the previous solution (default the problem's), `k` (--k) overrides the
    budgets of the variants that take it. The same on every robot that holds the problem:
    the choice of start compares two utilities every robot computes alike
    (docs/determinism.md), so it needs no message."""
    from swarm.nac.infer import load_model, plan, plan_with_outputs

    t0 = time.perf_counter()
    try:
        net = load_model(model if model is not None else os.environ.get(MODEL_ENV) or None)
    except (OSError, ValueError, KeyError) as e:
        raise SwarmError(f"cannot load the NAC model: {e}") from None
    if variant.budgets == "head":  # the only one that runs the K head
        ks, nu0, _ = plan_with_outputs(problem, net, team)
    else:
        nu0 = plan(problem, net, team)
        ks = RANDOM_K.of(problem, None, seed) if variant.budgets == "random" else \
            np.full(problem.n_robots, NAC_K, dtype=np.int64)
    think = time.perf_counter() - t0
    if k is not None and variant.takes_k:
        ks = np.full(problem.n_robots, k, dtype=np.int64)
    prev = problem.initial if initial is None else np.asarray(initial, dtype=np.int64)
    if variant.start == "previous":
        start = prev
    elif variant.start == "better":
        start = better_start(team, prev, nu0)
    else:
        start = nu0
    return ks, start, nu0, think


def better_start(team: TeamUtility, previous: np.ndarray, nu0: np.ndarray) -> np.ndarray:
    """NAC's start: the better of the previous solution and the network's nu_0 (ties: the
    previous, which moves no robot)."""
    return previous if team.rho(previous) >= team.rho(nu0) else nu0


def nac_robot(variant: NacVariant) -> Callable[[CoalitionProblem, int, TeamUtility, Options],
                                              Robot]:
    """The robot factory of a NAC-family algorithm: the network runs on the team graph of
    the robot's own problem (every robot that holds the problem computes the same plan);
    NAC, NACK and NACInit then run KS-COAL from it, HGAN executes its nu_0 (`PlanRobot`)."""
    def build(problem: CoalitionProblem, index: int, team: TeamUtility, o: Options) -> Robot:
        ks, start, nu0, _ = nac_start(problem, variant, o.k, o.seed, team, o.model)
        if variant.one_shot:
            return PlanRobot(index, nu0)
        return KsCoalRobot(index, problem, team, int(ks[index]), start, 0, BaseCache(team),
                           o.budget, variant.k_start(ks))
    return build


def _nac_solve(algo: str, variant: NacVariant):  # type: ignore[no-untyped-def]
    def run(problem: CoalitionProblem, team: TeamUtility, o: Options) -> SolveResult:
        """The network's start, then KS-COAL from it (HGAN: none). The JSON adds `k`
        (robot id -> k_i used; none for HGAN, which runs no chain) and `initial` (robot id
        -> task of the start)."""
        ks, start, nu0, think = nac_start(problem, variant, o.k, o.seed, team, o.model,
                                          o.initial)
        if variant.one_shot:
            res = SolveResult(algo, nu0, team.rho(nu0), 0, 0, 0, True, True, think)
            start = nu0
        else:
            res = run_ks_coal(problem, ks, o.rounds, start, o.network, team, o.refresh,
                              algo=algo, budget=o.budget, k_start=variant.k_start(ks))
            res.wall_s += think
        ids = [r.id for r in problem.robots]
        if not variant.one_shot:
            res.extra["k"] = {str(i): int(v) for i, v in zip(ids, ks)}
        res.extra["initial"] = {str(i): int(t)
                                for i, t in problem.assignment_to_ids(start).items()}
        res.extra["inference_s"] = think
        return res
    return run


_NAC = (("nac", (f"NAC: KS-COAL from the better of the network's initial assignment and the "
                f"previous solution, chains growing from {NAC_K_START} to k = {NAC_K} "
                "switches on a quiet best"), NAC),
        ("nack", ("NACK: the network's K head's k_i, KS-COAL from the previous solution "
                 "(ablation)"), NACK),
        ("nacinit", "NACInit: the network's initial assignment, random k_i, then KS-COAL",
         NACINIT),
        ("hgan", "HGAN: the network's initial assignment as it is, no exchange", HGAN))
for _name, _help, _variant in _NAC:
    register(Algorithm(name=_name, help=_help, solve=_nac_solve(_name, _variant),
                       robot=nac_robot(_variant), wire=None if _variant.one_shot else KS_WIRE,
                       family="nac", needs="model", exchanges=not _variant.one_shot,
                       takes_k=_variant.takes_k, quiet_when_idle=not _variant.one_shot))
