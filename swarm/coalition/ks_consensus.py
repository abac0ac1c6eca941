"""KS-COAL's consensus (paper eq. 9): which received best a robot adopts, merged with the
other received bests' independent improvements where that raises rho further.

A received best is a claim: its finder's utility with its assignment. The robot checks the
assignment (a valid one, with that key) and computes its rho; the claim must agree with it
(`claim_agrees`), so a robot on another processor, whose arithmetic differs in the last bits,
still reaches consensus, and a forged figure is refused (docs/ks_coal.md, "Robots on
different processors").
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarm.coalition.chains import BaseCache, GainEvaluator, apply
from swarm.coalition.ks_search import EPS
from swarm.model.problem import CoalitionProblem
from swarm.protocol.coalition import KsPacket
from swarm.transport.base import Envelope

# A received best's claimed utility is honest when it is within AGREE * max(1, |rho|) of the
# rho this robot computes for it: far above the last-bit differences of two processors'
# arithmetic, far below EPS for |rho| < 1000.
AGREE = 1e-12


def claim_agrees(rho: float, claimed: float) -> bool:
    """Whether a claimed utility is the rho computed here for the same assignment, up to
    the rounding of another processor: |rho - claimed| <= AGREE * max(1, |rho|). An
    infinite or NaN claim never agrees."""
    return abs(rho - claimed) <= AGREE * max(1.0, abs(rho))


@dataclass(frozen=True, slots=True)
class Best:
    """A robot's current best assignment, replaced whole when it changes."""

    assign: np.ndarray
    key: int  # its fingerprint (`assignment_key`)
    evaluator: GainEvaluator  # gains of switches on it
    # the figure that orders bests in consensus and goes on the wire: the one its finder
    # claimed (checked by `claim_agrees`), or else the rho computed here, so every robot that
    # holds a best holds the same number for it, whichever processor computed it
    utility: float
    round: int  # the round it became the best


@dataclass
class Verdict:
    """What a round's received bests mean for a robot."""

    rejected: int = 0  # received bests dropped: malformed, or a claim that is not its rho
    utility: float | None = None  # a higher agreeing figure for the best the robot holds
    adopt: np.ndarray | None = None  # the best to adopt instead
    adopt_key: int | None = None  # its key, None where it must be computed (a merge)
    claimed: float | None = None  # its figure, None where it is the rho computed here


def consensus(inbox: list[Envelope], best: Best, bases: BaseCache,
              problem: CoalitionProblem) -> Verdict:
    """Adopt the best received best if it beats `best` (utility, then key), merged with the
    other received bests' independent improvements where that raises rho further.

    Concurrent improvements found on one base by robots far apart touch different robots
    and tasks; re-applying each one's difference from our old best on top of the winner (the
    paper's re-application of stored transformations, eq. 9) keeps them all instead of
    discarding all but one. Only strict improvements are taken, so the best stays monotone.
    """
    verdict = Verdict()
    utility = best.utility
    cands: list[tuple[float, int, np.ndarray]] = []
    seen: set[int] = set()
    for env in inbox:
        pkt = env.payload
        if not isinstance(pkt, KsPacket) or pkt.best is None or pkt.key in seen:
            continue
        if pkt.key == best.key:
            # our best, at a figure computed elsewhere: the higher of two agreeing figures
            # is kept, so that the team ends with one
            if isinstance(pkt.utility, float) and pkt.utility > utility:
                if claim_agrees(best.evaluator.rho, pkt.utility):
                    utility = verdict.utility = pkt.utility
                else:
                    verdict.rejected += 1
            continue
        seen.add(pkt.key)
        base = bases.checked(pkt.key, pkt.best, problem)
        if base is None or not isinstance(pkt.utility, float):
            verdict.rejected += 1
            continue
        cands.append((pkt.utility, pkt.key, base))
    # Claims order the work; the rho computed here decides. rho is a function of the
    # assignment alone (the sum of each task's f over the task order), so an honest sender's
    # claim agrees with it (bit for bit on one kind of processor, within AGREE on any), and
    # only the candidate that would win is evaluated.
    cands.sort(key=lambda c: (c[0], c[1]), reverse=True)
    while cands:
        top_u, top_key, top = cands[0]
        if (top_u, top_key) <= (utility, best.key):
            return verdict
        if claim_agrees(bases.get(top_key, top, best.evaluator).rho, top_u):
            break
        verdict.rejected += 1  # its claimed utility is not its rho
        cands.pop(0)
    if not cands:
        return verdict
    merged = merge(top, top_key, [c[2] for c in cands[1:]], best, bases)
    if merged is top:
        verdict.adopt, verdict.adopt_key, verdict.claimed = top, top_key, top_u
    else:  # a best of our making: its utility is the rho computed here
        verdict.adopt = merged
    return verdict


def merge(top: np.ndarray, top_key: int, others: list[np.ndarray], best: Best,
          bases: BaseCache) -> np.ndarray:
    """`top` (fingerprint `top_key`) plus each other best's changes (relative to our old
    best) that raise rho."""
    if not others:
        return top
    ev = bases.get(top_key, top, best.evaluator)
    accum: dict[int, int] = {}
    gain = 0.0
    stacked = np.stack(others)
    rows, robots = np.nonzero((stacked != best.assign) & (stacked != top))
    tasks = stacked[rows, robots].tolist()
    cuts = np.searchsorted(rows, np.arange(len(others) + 1)).tolist()
    robots_l = robots.tolist()
    for j in range(len(others)):
        lo, hi = cuts[j], cuts[j + 1]
        if lo == hi:
            continue
        trial = dict(accum)
        trial.update(zip(robots_l[lo:hi], tasks[lo:hi]))
        g = ev.gain(tuple(sorted(trial.items())))
        if g > gain + EPS:
            accum, gain = trial, g
    return apply(tuple(sorted(accum.items())), top) if accum else top


__all__ = ["AGREE", "Best", "Verdict", "claim_agrees", "consensus", "merge"]
