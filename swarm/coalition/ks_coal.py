"""KS-COAL (paper Alg. 1): one robot's state machine, pure -- no transport, no clock.

Each round the robot
1. adopts a neighbour's better best assignment (consensus, eq. 9) and re-roots its own
   chains on it;
2. extends every chain received from a neighbour by one switch for each of its options,
   its current task (a no-op switch) and idle included (eq. 7), and keeps the best
   assignment it has seen (eq. 8);
3. adopts its best improvement, re-roots, and broadcasts its pending chains (and its best
   when that changed) in one packet.
Chains are carried as deltas against the sender's best (see chains.py), tagged with that
best's fingerprint; a chain built on another best is stale and dropped (its root
re-roots on the new best once the best reaches it). Per robot, a chain
state (delta, last robot = self) is dropped when the same delta already ended here with
at least as many switches left: it cannot reach anything the earlier one cannot. Why this
keeps the K-serial guarantee is written in docs/ks_coal.md.
"""
from __future__ import annotations

import math
from bisect import bisect_left
from collections import deque
from typing import Any

import numpy as np

from swarm.coalition.chains import EMPTY, BaseCache, apply, assignment_key
from swarm.coalition.registry import Wire
from swarm.model.problem import IDLE, CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.protocol.coalition import Delta, KsPacket
from swarm.protocol.messages import CoalitionPacket
from swarm.transport.base import Envelope

EPS = 1e-9  # an improvement must raise rho by more than this (docs/ks_coal.md)
# A received best's claimed utility is honest when it is within AGREE * max(1, |rho|) of the
# rho this robot computes for it: far above the last-bit differences of two processors'
# arithmetic, far below EPS for |rho| < 1000 (docs/ks_coal.md, "Robots on different
# processors").
AGREE = 1e-12
MAX_CHAIN = 64  # a received chain claiming more switches left than this is malformed


class KsCoalRobot:
    """Robot i of KS-COAL with chain budget k_i.

    `refresh` > 0 makes the robot re-root its chains and re-announce its best every
    `refresh` rounds, so that chains or bests lost on a faulty radio are sent again.
    `budget` > 0 bounds the received chains it extends per round (the paper's "selected
    message"): the rest wait in a first-in first-out queue, so a round's work is bounded;
    nothing is dropped, so the search is still complete when the queue drains, and the
    robot is not idle before. A chain state (delta, switches left) that this robot has
    already extended on its present best is skipped when it comes up again, without
    spending the budget: extending it again would add nothing. (A gain-ordered queue gave
    the same utility after 20 rounds on the default snapshot and cost 25-45% more time, so
    FIFO it is.)

    `k_start` < k makes the chain budget grow (NAC's schedule, docs/nac.md): the robot roots
    chains of `k_start` switches on each new best, and one switch longer each round it ends
    quiet (its best unchanged that round, nothing left to send or queued), up to k. A robot
    is idle only at k, so a converged run is k-serial stable as with a fixed k.
    """

    def __init__(self, index: int, problem: CoalitionProblem, team: TeamUtility, k: int,
                 initial: np.ndarray, refresh: int = 0, bases: BaseCache | None = None,
                 budget: int = 0, k_start: int | None = None) -> None:
        if k < 1:
            raise ValueError(f"k must be >= 1, got {k}")
        if k_start is not None and not 1 <= k_start <= k:
            raise ValueError(f"k_start must be in 1..k ({k}), got {k_start}")
        if refresh and budget:
            # periodic re-flooding can outrun a bounded budget for ever, and then no
            # round ever has every queue empty: the search would never be certified
            raise ValueError("refresh and budget cannot be combined (use one or the other)")
        self.i = index
        self.k_max = int(k)
        self.k_start = self.k_max if k_start is None else int(k_start)
        self.k = self.k_start  # the budget of the chains rooted now
        self.options = problem.options(index)
        self.option_set = frozenset(self.options)
        self.problem = problem
        self.team = team
        self.bases = bases or BaseCache(team)
        self.refresh = refresh
        self.budget = budget
        # received chains waiting, as [packet's chains, index of the next one]: a packet
        # is queued whole and read lazily, since a new best empties the queue and most
        # queued chains are never taken
        self.queue: deque[list[Any]] = deque()
        self.extended: set[tuple[Delta, int]] = set()
        self.round = 0
        self.changes = 0  # how often the best changed (own improvement or adoption)
        self.improvements = 0  # how often this robot's own chains improved the best
        self.stale = 0  # received chains dropped because they were built on another best
        self.rejected = 0  # received bests dropped as invalid
        # robot -> switches of it in the improvements this robot found (NAC's J*)
        self.raised: dict[int, int] = {}
        # robot -> the fewest switches left on an improvement it took part in
        self.raised_left: dict[int, int] = {}
        self._adopt(np.asarray(initial, dtype=np.int64).copy(), None)

    # ------------------------------------------------------------ state
    def _adopt(self, assign: np.ndarray, key: int | None, claimed: float | None = None) -> None:
        """Make `assign` the best. Its utility `best_u`, which orders bests in consensus and
        goes on the wire, is the one its finder claimed (`claimed`, checked by `agrees`)
        or else the rho computed here; so every robot that holds a best holds the same
        number for it, whichever processor computed it. Our own improvements are judged on
        the rho computed here (`evaluator.rho`)."""
        parent = getattr(self, "evaluator", None)
        self.best = assign
        self.key = assignment_key(assign) if key is None else key
        self.evaluator = self.bases.get(self.key, assign, parent)
        self.best_u = self.evaluator.rho if claimed is None else claimed
        self.changed_round = self.round
        self.announce = True
        self.pending: list[tuple[Delta, int, float]] = []
        self.queue = deque()
        self.extended = set()
        self.k = self.k_start
        self._reroot()

    def _reroot(self) -> None:
        # what joining each option adds on a chain that leaves it alone, on this base
        self._joins = self.evaluator.joins(self.i, self.options)
        self._base_task = self.evaluator.base_list[self.i]
        self.seen: dict[Delta, int] = {}
        self.cand: Delta = EMPTY
        self.cand_left = 0  # the candidate chain's switches left after ours
        self.cand_gain = EPS
        self.rooted_round = self.round
        self._extend(EMPTY, self.k, 0.0)

    def _extend(self, delta: Delta, remaining: int, gain: float,
                own: int | None = None) -> None:
        """Append each of our switches to a chain that may take `remaining` more (eq. 7),
        keep the best resulting assignment (eq. 8), queue the chains that may still grow.

        Leaving our current task costs the same whichever task we switch to, so it is
        computed once; joining a task the delta leaves alone gains the same on every chain
        (`GainEvaluator.joins`); a dominated chain state is skipped before its gain is
        computed. Deltas are sorted by robot with one entry each (`_own_switch`), so ours
        is spliced in at its place; `own` is where ours is in `delta` (None: look)."""
        left = remaining - 1
        if self.seen.get(delta, -1) >= left:
            # `delta` already ended here with at least `left` switches left, and every
            # switch of ours on it was produced then, with as many left: all dominated
            return
        self._grow(delta, left, gain, _own_switch(delta, self.problem.switches, self.i)
                   if own is None else own)

    def _grow(self, delta: Delta, left: int, gain: float, own: int) -> None:
        """`_extend` of an undominated chain; `own` is the position of our switch in
        `delta` (-1: none). A chain with one switch left (`left` 0) is `_grow_last`'s."""
        if left == 0:
            self._grow_last(delta, gain, own)
            return
        i = self.i
        base_task = self._base_task
        if own < 0:
            cur, rest = base_task, delta
        else:
            cur, rest = delta[own][1], delta[:own] + delta[own + 1:]
        leave, touched = self.evaluator.moves(delta, i, cur, self.option_set)
        joins = self._joins
        seen = self.seen
        pos = bisect_left(rest, (i, IDLE - 1))
        lo, hi = rest[:pos], rest[pos:]
        pending = self.pending
        for m in self.options:
            if m == cur:
                d2, g2 = delta, gain
            else:
                d2 = lo + ((i, m),) + hi if m != base_task else rest
                if seen.get(d2, -1) >= left:
                    continue
                if m == IDLE:
                    g2 = gain + leave + 0.0
                elif m in touched:
                    g2 = gain + leave + touched[m]
                else:
                    g2 = gain + leave + joins[m]
            seen[d2] = left
            if g2 > self.cand_gain:
                self.cand, self.cand_gain, self.cand_left = d2, g2, left
            pending.append((d2, left, g2))

    def _grow_last(self, delta: Delta, gain: float, own: int) -> None:
        """`_grow` of a chain with one switch left (a chain's last switch: most of them):
        each of our switches is evaluated, none passed on, so a result's delta is built
        only when it beats the candidate, and only `delta` is marked as ended here with
        none left: every switch of ours on it has now been evaluated, which is what the
        dominance test needs. `GainEvaluator.moves` inline (its `after` and `leave`),
        each touched task's change computed where it is read: the same floats in the same
        order."""
        i = self.i
        base_task = self._base_task
        if own < 0:
            cur, rest = base_task, delta
        else:
            cur, rest = delta[own][1], delta[:own] + delta[own + 1:]
        ev = self.evaluator
        after = ev.after(delta)
        leave = ev.leave(after, i, cur)
        f_mask = ev.team.f_mask
        mm = ev.team.m
        bit = 1 << i
        joins = self._joins
        seen = self.seen
        base_g = gain + leave
        cand_gain = self.cand_gain
        for m in self.options:
            if m == cur:  # our no-op switch: the chain as it came
                g2 = gain
            elif m == IDLE:
                g2 = base_g + 0.0
            else:
                got = after.get(m)
                if got is None:
                    g2 = base_g + joins[m]
                else:
                    members, value = got
                    if value is None:
                        value = got[1] = f_mask(m, members)
                    g2 = base_g + (f_mask(m, members | bit) - value) / mm
            if g2 <= cand_gain:
                continue
            if m == cur:
                d2 = delta
            elif m == base_task:
                d2 = rest
            else:
                pos = bisect_left(rest, (i, IDLE - 1))
                d2 = rest[:pos] + ((i, m),) + rest[pos:]
            if seen.get(d2, -1) >= 0:
                continue
            seen[d2] = 0
            self.cand, self.cand_gain, self.cand_left = d2, g2, 0
            cand_gain = g2
        seen[delta] = 0

    @property
    def own_task(self) -> int:
        return int(self.best[self.i])

    @property
    def caught_up(self) -> bool:
        """No chain waits in the queue and the robot's own chains have their full budget k
        (work still waiting is work not yet done)."""
        return not self.queue and self.k == self.k_max

    @property
    def idle(self) -> bool:
        """Nothing to send: every chain through this robot has been extended and passed on
        (and its own chains have their full budget k)."""
        return not self.pending and not self.announce and self.caught_up

    # ------------------------------------------------------------ one round
    def step(self, inbox: list[Envelope]) -> KsPacket | None:
        self.round += 1
        self._consensus(inbox)
        for env in inbox:
            pkt = env.payload
            if not isinstance(pkt, KsPacket):
                self.rejected += 1
                continue
            if pkt.key != self.key:
                self.stale += len(pkt.chains)
                continue
            if self.budget:
                self._enqueue(pkt.chains)
                continue
            self._receive(pkt.chains)
        if self.budget:
            self._take(self.budget)
        while self.cand_gain > EPS:
            new = apply(self.cand, self.best)
            key = assignment_key(new)
            if self.bases.get(key, new, self.evaluator).rho <= self.evaluator.rho + EPS / 2:
                # a claimed gain that the exact rho does not confirm (rounding or a bad
                # peer) is not taken: the best only ever goes up
                self.rejected += 1
                self.cand, self.cand_gain = EMPTY, EPS
                break
            self.improvements += 1
            self.changes += 1
            for r, _ in self.cand:  # the robots whose switches made this improvement
                self.raised[r] = self.raised.get(r, 0) + 1
                # and the fewest switches any chain of theirs had left (NAC's chain label)
                self.raised_left[r] = min(self.raised_left.get(r, MAX_CHAIN), self.cand_left)
            self._adopt(new, key)
        if self.refresh and self.round - self.rooted_round >= self.refresh:
            # the chains just extended for our neighbours (pending) are kept: only our
            # own chains are rooted again, and our best re-announced
            self._reroot()
            self.announce = True
        if (self.k < self.k_max and self.changed_round < self.round and not self.pending
                and not self.queue):
            self.k += 1  # quiet on this best: root longer chains on it
            self._reroot()
        return self._emit()

    def _enqueue(self, chains: Any) -> None:
        """Queue a packet's chains (a tuple of chains; anything else is dropped and counted)."""
        if type(chains) is not tuple:
            self.rejected += 1
        elif chains:
            self.queue.append([chains, 0])

    def _take(self, budget: int) -> None:
        """Extend up to `budget` queued chains, first in first out. A chain is checked when
        it is taken (a malformed one is dropped, counted, and spends the budget); one whose
        state this robot already extended on its present best is skipped for free."""
        queue, extended = self.queue, self.extended
        while budget > 0 and queue:
            head = queue[0]
            chains, pos = head
            chain = chains[pos]
            if pos + 1 < len(chains):
                head[1] = pos + 1
            else:
                queue.popleft()
            own = self._own_if_well_formed(chain)
            if own == BAD:
                self.rejected += 1
                budget -= 1
                continue
            state = (chain[0], chain[1])
            if state in extended:
                continue
            extended.add(state)
            budget -= 1
            self._extend(chain[0], chain[1], chain[2], own)

    def _receive(self, chains: Any) -> None:
        """Extend each received chain unless it is dominated (see `_extend`) or malformed
        (dropped and counted: the rules of `_own_if_well_formed`, here with the dominance
        test between them). The dominance test comes before the check of the chain's switches: a
        dominated chain is dropped whatever it holds, since a delta equal to one already
        extended here adds nothing (on KS3 44% of received chains are). The hot path of
        KS-COAL."""
        if type(chains) is not tuple:
            self.rejected += 1
            return
        seen = self.seen
        switches = self.problem.switches
        i = self.i
        isfinite = math.isfinite
        grow, grow_last = self._grow, self._grow_last
        for chain in chains:
            try:
                delta, remaining, gain = chain
                # `_head_ok`, inline (a call per chain is measurable here)
                if not (type(remaining) is int and 0 < remaining <= MAX_CHAIN
                        and type(gain) is float and isfinite(gain) and type(delta) is tuple):
                    self.rejected += 1
                    continue
                if seen.get(delta, -1) >= remaining - 1:
                    continue
                # `_own_switch`, inline
                last = own = -1
                for pos, pair in enumerate(delta):
                    if pair not in switches:  # (an unhashable pair raises TypeError)
                        own = BAD
                        break
                    r, t = pair
                    if type(r) is not int or type(t) is not int or r <= last:
                        own = BAD
                        break
                    last = r
                    if r == i:
                        own = pos
            except (TypeError, ValueError):  # not a triple, or an unhashable delta or pair
                self.rejected += 1
                continue
            if own == BAD:
                self.rejected += 1
            elif remaining == 1:
                grow_last(delta, gain, own)
            else:
                grow(delta, remaining - 1, gain, own)

    def _own_if_well_formed(self, chain: Any) -> int:
        """Where our switch is in a received chain's delta (-1: none), or BAD unless it
        names real robots on options they have, in robot order and each once (as `_extend`
        builds them), with a sane budget and a finite gain (a BAD one is dropped and
        counted, never a crash)."""
        try:
            delta, remaining, gain = chain
        except (TypeError, ValueError):
            return BAD
        if not _head_ok(delta, remaining, gain):
            return BAD
        return _own_switch(delta, self.problem.switches, self.i)

    def _consensus(self, inbox: list[Envelope]) -> None:
        """Adopt the best received best if it beats ours (utility, then key), merged with
        the other received bests' independent improvements where that raises rho further.

        Concurrent improvements found on one base by robots far apart touch different
        robots and tasks; re-applying each one's difference from our old best on top of
        the winner (the paper's re-application of stored transformations, eq. 9) keeps
        them all instead of discarding all but one. Only strict improvements are taken,
        so the best stays monotone.
        """
        cands: list[tuple[float, int, np.ndarray]] = []
        seen: set[int] = set()
        for env in inbox:
            pkt = env.payload
            if not isinstance(pkt, KsPacket) or pkt.best is None or pkt.key in seen:
                continue
            if pkt.key == self.key:
                # our best, at a figure computed elsewhere: the higher of two agreeing
                # figures is kept, so that the team ends with one
                if isinstance(pkt.utility, float) and pkt.utility > self.best_u:
                    if agrees(self.evaluator.rho, pkt.utility):
                        self.best_u, self.announce = pkt.utility, True
                    else:
                        self.rejected += 1
                continue
            seen.add(pkt.key)
            base = self.bases.checked(pkt.key, pkt.best, self.problem)
            if base is None or not isinstance(pkt.utility, float):
                self.rejected += 1
                continue
            cands.append((pkt.utility, pkt.key, base))
        # Claims order the work; the rho computed here decides. rho is a function of the
        # assignment alone (the sum of each task's f over the task order), so an honest
        # sender's claim agrees with it (bit for bit on one kind of processor, within
        # AGREE on any), and only the candidate that would win is evaluated.
        cands.sort(key=lambda c: (c[0], c[1]), reverse=True)
        while cands:
            top_u, top_key, top = cands[0]
            if (top_u, top_key) <= (self.best_u, self.key):
                return
            if agrees(self.bases.get(top_key, top, self.evaluator).rho, top_u):
                break
            self.rejected += 1  # its claimed utility is not its rho
            cands.pop(0)
        if not cands:
            return
        merged = self._merge(top, [c[2] for c in cands[1:]])
        self.changes += 1
        if merged is top:
            self._adopt(top, top_key, claimed=top_u)
        else:  # a best of our making: its utility is the rho computed here
            self._adopt(merged, None)

    def _merge(self, top: np.ndarray, others: list[np.ndarray]) -> np.ndarray:
        """`top` plus each other best's changes (relative to our old best) that raise rho."""
        if not others:
            return top
        ev = self.bases.get(assignment_key(top), top, self.evaluator)
        accum: dict[int, int] = {}
        gain = 0.0
        stacked = np.stack(others)
        rows, robots = np.nonzero((stacked != self.best) & (stacked != top))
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

    def _emit(self) -> KsPacket | None:
        if not self.pending and not self.announce:
            return None  # (chains still queued are not news to anyone)
        best = tuple(self.best.tolist()) if self.announce else None
        pkt = KsPacket(self.key, self.best_u, best, tuple(self.pending))
        self.pending = []
        self.announce = False
        return pkt


def agrees(rho: float, claimed: float) -> bool:
    """Whether a claimed utility is the rho computed here for the same assignment, up to
    the rounding of another processor: |rho - claimed| <= AGREE * max(1, |rho|). An
    infinite or NaN claim never agrees."""
    return abs(rho - claimed) <= AGREE * max(1.0, abs(rho))


BAD = -2  # `_own_switch` of a malformed delta


def _head_ok(delta: Any, remaining: Any, gain: Any) -> bool:
    """A received chain's delta is a tuple, its switches left an int in 1..MAX_CHAIN and its
    gain a finite float (a bool is not an int here, nor an int a float)."""
    return (type(remaining) is int and 0 < remaining <= MAX_CHAIN
            and type(gain) is float and math.isfinite(gain) and type(delta) is tuple)


def _own_switch(delta: tuple[Any, ...], switches: frozenset[tuple[int, int]],
                i: int) -> int:
    """Where robot i's switch is in a received delta (-1: none), or BAD unless every pair
    is a switch of the problem, its robot and task ints (1.0 == 1 in the set), robots in
    increasing order (so each once), as `_extend` builds them."""
    last = own = -1
    try:
        for pos, pair in enumerate(delta):
            if pair not in switches:  # (an unhashable pair raises TypeError)
                return BAD
            r, t = pair
            if type(r) is not int or type(t) is not int or r <= last:
                return BAD
            last = r
            if r == i:
                own = pos
    except (TypeError, ValueError):
        return BAD
    return own


def message_count(pkt: KsPacket) -> int:
    """Chain messages in a packet; a best assignment alone counts as one message."""
    return pkt.messages


def _heartbeat(robot: KsCoalRobot) -> KsPacket:
    """What a robot with nothing to send says: its best's key and figure, no chain."""
    return KsPacket(robot.key, robot.best_u, None, ())


# how KS-COAL's packets cross a process boundary (swarm.coalition.registry)
KS_WIRE = Wire(packet=CoalitionPacket, messages=message_count, heartbeat=_heartbeat,
               to_wire=lambda pkt, *, step, trigger, round: CoalitionPacket.from_ks(
                   pkt, step=step, trigger=trigger, round=round),
               from_wire=lambda packet: packet.ks(),
               empty=lambda packet: not packet.chains and packet.best is None)
