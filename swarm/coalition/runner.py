"""Drives the KS-COAL robots round by round over the in-memory network.

The same robots run in-process here (benches, tests, `swarm solve`, `swarm sim`) and one
per process over Zenoh (agent/); only the radio differs. The robot factories
(`ks_family_robot`, `nac_robot`, `rl_robot`) build one robot as this driver does, for an
agent process; `swarm.coalition.algorithms` registers them.
"""
from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from swarm.coalition.chains import BaseCache, assignment_key
from swarm.coalition.ks_coal import KsCoalRobot, message_count
from swarm.coalition.registry import Options, Robot
from swarm.coalition.result import SolveResult
from swarm.coalition.rounds import exchange_round, islands_agree, settled
from swarm.errors import SwarmError
from swarm.model.problem import CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.transport.base import Envelope
from swarm.transport.memory import MemoryNetwork

DEFAULT_K = 2
# NAC's chain budget, the same for every robot (the K head's k_i did not beat it from the
# same start, docs/nac.md, "The chain budget", so NAC does not run the head): chains start
# at NAC_K_START switches on each new best and grow by one each round the robot ends quiet,
# up to NAC_K, the k that the converged result is serial stable for (KsCoalRobot's k_start)
NAC_K = 2
NAC_K_START = 1
# max-sum's message damping as `solve` runs it: its best of 0, 0.5, 0.9 (docs/baselines.md)
FMS_DAMPING = 0.5
# where a NAC agent finds its model when none is given: every agent must hold the same file
MODEL_ENV = "SWARM_NAC_MODEL"
POLICY_ENV = "SWARM_RL_POLICY"  # the same for the RL policy


@dataclass(frozen=True)
class ChainBudgets:
    """How a run of the KS family gives each robot its k_i: `fixed` for every robot
    (KS1-KS4), `drawn` from 1..4 by the seed (Random-K), or else the problem file's k_i
    (default `DEFAULT_K`), which `--k` overrides."""

    fixed: int | None = None
    drawn: bool = False

    @property
    def takes_k(self) -> bool:
        """Whether `--k` means something here."""
        return self.fixed is None and not self.drawn

    def of(self, problem: CoalitionProblem, k: int | None, seed: int) -> np.ndarray:
        n = problem.n_robots
        if self.fixed is not None:
            return np.full(n, self.fixed, dtype=np.int64)
        if self.drawn:
            return np.random.default_rng(seed).integers(1, 5, size=n)
        if k is not None:
            return np.full(n, k, dtype=np.int64)
        return problem.chain_budgets(DEFAULT_K)


RANDOM_K = ChainBudgets(drawn=True)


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


def run_ks_coal(problem: CoalitionProblem, ks: np.ndarray, rounds: int = 200,
                initial: np.ndarray | None = None, network: MemoryNetwork | None = None,
                team: TeamUtility | None = None, refresh: int = 0, patience: int | None = None,
                algo: str = "ks", budget: int = 0, k_start: int | None = None) -> SolveResult:
    """Run KS-COAL for at most `rounds` rounds; stop early once converged.

    Converged (no faults): every robot holds the same best and nothing is left to send,
    so every chain rooted on that best has been extended to its budget (docs/ks_coal.md).
    With `refresh` > 0 robots keep re-sending; then converged means every robot has held
    the same best for `patience` rounds (default refresh + max k + 1: one full re-sent epoch).
    """
    team = team or TeamUtility(problem)
    net = network if network is not None else MemoryNetwork(problem.neighbours)
    init = problem.initial if initial is None else np.asarray(initial, dtype=np.int64)
    if not problem.is_valid(init):
        raise SwarmError("initial assignment puts a robot on a task outside its capable set")
    bases = BaseCache(team)
    robots = [KsCoalRobot(i, problem, team, int(ks[i]), init, refresh, bases, budget,
                          None if k_start is None else min(k_start, int(ks[i])))
              for i in range(problem.n_robots)]
    if patience is None:
        patience = refresh + int(max(ks, default=1)) + 1
    start = time.perf_counter()
    history: list[dict[str, float]] = []
    converged = False
    done = 0
    for r in range(1, rounds + 1):
        exchange_round(robots, net, message_count)
        done = r
        history.append(_snapshot(r, start, robots, team, net))
        if refresh:
            converged = _islands_agree(problem, robots) and all(
                r - rb.changed_round >= patience and rb.caught_up for rb in robots)
        else:
            converged = settled(problem, {i: rb.key for i, rb in enumerate(robots)},
                                all(rb.idle for rb in robots), net.in_flight())
        if converged:
            break
    return _result(algo, problem, robots, team, net, done, converged,
                   time.perf_counter() - start, history)


class PlanRobot:
    """A robot that executes a plan it computed alone, with no exchange: HGAN's, the
    network's nu_0 (every robot that holds the problem computes the same), or RL's. It answers
    rounds as a `KsCoalRobot` does, sends nothing and is idle from the start, so a lockstep
    clock settles after one round and a realtime agent runs its rounds empty."""

    def __init__(self, index: int, assign: np.ndarray) -> None:
        self.i = index
        self.best = np.asarray(assign, dtype=np.int64)
        self.key = assignment_key(self.best)
        self.round = 0
        self.idle = True

    @property
    def own_task(self) -> int:
        return int(self.best[self.i])

    def step(self, inbox: list[Envelope]) -> None:
        self.round += 1


def ks_family_robot(budgets: ChainBudgets) -> Callable[
        [CoalitionProblem, int, TeamUtility, Options], KsCoalRobot]:
    """The robot factory of a KS-family algorithm: robot `index` with its k_i (`budgets`)
    from the problem's start, as `run_ks_coal` builds it."""
    def build(problem: CoalitionProblem, index: int, team: TeamUtility,
              o: Options) -> KsCoalRobot:
        ks = budgets.of(problem, o.k, o.seed)
        return KsCoalRobot(index, problem, team, int(ks[index]), problem.initial, 0,
                           BaseCache(team), o.budget)
    return build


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


def rl_robot(problem: CoalitionProblem, index: int, team: TeamUtility, o: Options) -> PlanRobot:
    """An RL robot: the policy's choices (each robot needs only its own, from its own
    observation), executed with no exchange."""
    return PlanRobot(index, rl_plan(problem, team, o.policy)[0])


def _islands_agree(problem: CoalitionProblem, robots: list[KsCoalRobot]) -> bool:
    """Every robot holds the same best as the rest of its communication component."""
    return islands_agree(problem, {i: rb.key for i, rb in enumerate(robots)})


def executed(robots: list[KsCoalRobot]) -> np.ndarray:
    """What the team does: each robot takes its own task from its own best."""
    return np.array([rb.own_task for rb in robots], dtype=np.int64)


def _snapshot(r: int, start: float, robots: list[KsCoalRobot], team: TeamUtility,
              net: MemoryNetwork) -> dict[str, float]:
    return {"round": r, "wall_s": time.perf_counter() - start,
            "best": max(rb.best_u for rb in robots) if robots else 0.0,
            "utility": team.rho(executed(robots)),
            "messages": net.counters.messages, "packets": net.counters.packets}


def _result(algo: str, problem: CoalitionProblem, robots: list[KsCoalRobot], team: TeamUtility,
            net: MemoryNetwork, rounds: int, converged: bool, wall: float,
            history: list[dict[str, float]]) -> SolveResult:
    assign = executed(robots)
    raised = np.zeros(problem.n_robots, dtype=np.int64)
    left = np.full(problem.n_robots, -1, dtype=np.int64)
    for rb in robots:
        for r, n in rb.raised.items():
            raised[r] += n
        for r, n in rb.raised_left.items():
            left[r] = n if left[r] < 0 else min(left[r], n)
    extra = {"stale_chains": sum(rb.stale for rb in robots),
             # per robot, its switches that were part of an improvement of the best (J*)
             "raising_switches": raised.tolist(),
             # per robot, the fewest switches left on an improvement it was part of (-1: none)
             "raising_left": left.tolist(),
             "rejected": sum(rb.rejected for rb in robots),
             "dropped_packets": net.counters.dropped,
             # the chain budgets (a growing budget's full k)
             "k": [rb.k_max for rb in robots] if len({rb.k_max for rb in robots}) > 1 else
             (robots[0].k_max if robots else None)}
    return SolveResult(algo, assign, team.rho(assign), net.counters.messages,
                       net.counters.packets, rounds, converged,
                       _islands_agree(problem, robots), wall, history, extra)
