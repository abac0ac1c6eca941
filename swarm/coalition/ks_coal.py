"""KS-COAL (paper Alg. 1): one robot's state machine, pure -- no transport, no clock.

Each round the robot
1. adopts a neighbour's better best assignment (consensus, eq. 9: `ks_consensus`) and
   re-roots its own chains on it;
2. extends every chain received from a neighbour by one switch for each of its options,
   its current task (a no-op switch) and idle included (eq. 7), and keeps the best
   assignment it has seen (eq. 8: `ks_search`);
3. adopts its best improvement, re-roots, and broadcasts its pending chains (and its best
   when that changed) in one packet.
Chains are carried as deltas against the sender's best (chains.py), tagged with that best's
fingerprint; a chain built on another best is stale and dropped (its root re-roots on the
new best once the best reaches it). Why this keeps the K-serial guarantee is written in
docs/ks_coal.md.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from swarm.coalition.chains import BaseCache, apply, assignment_key
from swarm.coalition.ks_checks import MAX_CHAIN
from swarm.coalition.ks_consensus import Best, consensus
from swarm.coalition.ks_search import EPS, ChainSearch
from swarm.coalition.registry import Wire
from swarm.model.problem import CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.protocol.coalition import Delta, KsPacket
from swarm.protocol.messages import KsWirePacket
from swarm.transport.base import Envelope


class KSchedule:
    """The chain budget of the chains a robot roots: k_max, or NAC's growing budget
    (docs/nac.md), which starts at `k_start` on each new best and grows by one switch each
    round the robot ends quiet, up to k_max."""

    def __init__(self, k: int, k_start: int | None = None) -> None:
        if k < 1:
            raise ValueError(f"k must be >= 1, got {k}")
        if k_start is not None and not 1 <= k_start <= k:
            raise ValueError(f"k_start must be in 1..k ({k}), got {k_start}")
        self.k_max = int(k)
        self.k_start = self.k_max if k_start is None else int(k_start)
        self.k = self.k_start

    @property
    def full(self) -> bool:
        return self.k == self.k_max

    def reset(self) -> None:
        self.k = self.k_start


class KsCoalRobot:
    """Robot i of KS-COAL with chain budget k_i.

    `refresh` > 0 makes the robot re-root its chains and re-announce its best every
    `refresh` rounds, so that chains or bests lost on a faulty radio are sent again.
    `budget` > 0 bounds the received chains it extends per round (`ChainSearch`).
    `k_start` < k makes the chain budget grow (`KSchedule`). A robot is idle only at k, so
    a converged run is k-serial stable as with a fixed k.
    """

    def __init__(self, index: int, problem: CoalitionProblem, team: TeamUtility, k: int,
                 initial: np.ndarray, refresh: int = 0, bases: BaseCache | None = None,
                 budget: int = 0, k_start: int | None = None) -> None:
        if refresh and budget:
            # periodic re-flooding can outrun a bounded budget for ever, and then no
            # round ever has every queue empty: the search would never be certified
            raise ValueError("refresh and budget cannot be combined (use one or the other)")
        self.schedule = KSchedule(k, k_start)
        self.i = index
        self.problem = problem
        self.team = team
        self.bases = bases or BaseCache(team)
        self.refresh = refresh
        self.round = 0
        self.announce = True  # whether the next packet carries the best
        self.changes = 0  # how often the best changed (own improvement or adoption)
        self.improvements = 0  # how often this robot's own chains improved the best
        self.stale = 0  # received chains dropped because they were built on another best
        self._rejected = 0  # received bests, packets and unconfirmed gains dropped
        # robot -> switches of it in the improvements this robot found (NAC's J*)
        self.raised: dict[int, int] = {}
        # robot -> the fewest switches left on an improvement it took part in
        self.raised_left: dict[int, int] = {}
        start = np.asarray(initial, dtype=np.int64).copy()
        key = assignment_key(start)
        evaluator = self.bases.get(key, start)
        self.search = ChainSearch(index, problem, evaluator, budget)
        self.current = Best(start, key, evaluator, evaluator.rho, 0)
        self._restart()

    # ------------------------------------------------------------ state
    @property
    def best(self) -> np.ndarray:
        return self.current.assign

    @property
    def key(self) -> int:
        return self.current.key

    @property
    def best_u(self) -> float:
        """The best's figure (`Best.utility`)."""
        return self.current.utility

    @property
    def changed_round(self) -> int:
        return self.current.round

    @property
    def k(self) -> int:
        """The budget of the chains rooted now."""
        return self.schedule.k

    @property
    def k_max(self) -> int:
        return self.schedule.k_max

    @property
    def pending(self) -> list[tuple[Delta, int, float]]:
        return self.search.pending

    @property
    def rejected(self) -> int:
        """Everything received and dropped: malformed chains, bests and packets, and claimed
        gains the exact rho does not confirm."""
        return self._rejected + self.search.rejected

    @property
    def own_task(self) -> int:
        return int(self.current.assign[self.i])

    @property
    def caught_up(self) -> bool:
        """No chain waits in the queue and the robot's own chains have their full budget k
        (work still waiting is work not yet done)."""
        return not self.search.queue and self.schedule.full

    @property
    def idle(self) -> bool:
        """Nothing to send: every chain through this robot has been extended and passed on
        (and its own chains have their full budget k)."""
        return not self.search.pending and not self.announce and self.caught_up

    def _adopt(self, assign: np.ndarray, key: int | None, claimed: float | None = None) -> None:
        """Make `assign` the best, at the figure its finder claimed (checked by consensus)
        or else the rho computed here. Our own improvements are judged on the rho computed
        here."""
        key = assignment_key(assign) if key is None else key
        evaluator = self.bases.get(key, assign, self.current.evaluator)
        self.current = Best(assign, key, evaluator,
                            evaluator.rho if claimed is None else claimed, self.round)
        self._restart()

    def _restart(self) -> None:
        """Announce the new best and search on it from k_start."""
        self.announce = True
        self.schedule.reset()
        self.search.reset(self.current.evaluator)
        self.search.root(self.schedule.k, self.round)

    # ------------------------------------------------------------ one round
    def step(self, inbox: list[Envelope]) -> KsPacket | None:
        self.round += 1
        self._consensus(inbox)
        search = self.search
        for env in inbox:
            pkt = env.payload
            if not isinstance(pkt, KsPacket):
                self._rejected += 1
            elif pkt.key != self.current.key:
                self.stale += len(pkt.chains)
            elif search.budget:
                search.enqueue(pkt.chains)
            else:
                search.receive(pkt.chains)
        if search.budget:
            search.take(search.budget)
        self._improve()
        if self.refresh and self.round - search.rooted_round >= self.refresh:
            # the chains just extended for our neighbours (pending) are kept: only our
            # own chains are rooted again, and our best re-announced
            search.root(self.schedule.k, self.round)
            self.announce = True
        if (not self.schedule.full and self.current.round < self.round and not search.pending
                and not search.queue):
            self.schedule.k += 1  # quiet on this best: root longer chains on it
            search.root(self.schedule.k, self.round)
        return self._emit()

    def _improve(self) -> None:
        """Adopt the search's best improvement while the exact rho confirms it."""
        search = self.search
        while search.cand_gain > EPS:
            new = apply(search.cand, self.current.assign)
            key = assignment_key(new)
            if self.bases.get(key, new, search.evaluator).rho <= search.evaluator.rho + EPS / 2:
                # a claimed gain that the exact rho does not confirm (rounding or a bad
                # peer) is not taken: the best only ever goes up
                self._rejected += 1
                search.drop_candidate()
                break
            self.improvements += 1
            self.changes += 1
            for r, _ in search.cand:  # the robots whose switches made this improvement
                self.raised[r] = self.raised.get(r, 0) + 1
                # and the fewest switches any chain of theirs had left (NAC's chain label)
                self.raised_left[r] = min(self.raised_left.get(r, MAX_CHAIN), search.cand_left)
            self._adopt(new, key)

    def _consensus(self, inbox: list[Envelope]) -> None:
        """Apply `ks_consensus.consensus` to this round's inbox."""
        verdict = consensus(inbox, self.current, self.bases, self.problem)
        self._rejected += verdict.rejected
        if verdict.utility is not None:
            self.current = replace(self.current, utility=verdict.utility)
            self.announce = True
        if verdict.adopt is not None:
            self.changes += 1
            self._adopt(verdict.adopt, verdict.adopt_key, verdict.claimed)

    def _emit(self) -> KsPacket | None:
        if not self.search.pending and not self.announce:
            return None  # (chains still queued are not news to anyone)
        best = tuple(self.current.assign.tolist()) if self.announce else None
        pkt = KsPacket(self.current.key, self.current.utility, best, self.search.take_pending())
        self.announce = False
        return pkt


def message_count(pkt: KsPacket) -> int:
    """Chain messages in a packet; a best assignment alone counts as one message."""
    return pkt.messages


def _heartbeat(robot: KsCoalRobot) -> KsPacket:
    """What a robot with nothing to send says: its best's key and figure, no chain."""
    return KsPacket(robot.key, robot.best_u, None, ())


# how KS-COAL's packets cross a process boundary (swarm.coalition.registry)
KS_WIRE = Wire(packet=KsWirePacket, messages=message_count, heartbeat=_heartbeat,
               to_wire=lambda pkt, *, step, trigger, round: KsWirePacket.from_ks(
                   pkt, step=step, trigger=trigger, round=round),
               from_wire=lambda packet: packet.ks(),
               empty=lambda packet: not packet.chains and packet.best is None)
