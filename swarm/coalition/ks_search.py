"""KS-COAL's chain search at one robot (paper Alg. 1, eqs. 7-8): the chains it roots on its
best, the received chains it extends by each of its switches, and the best improvement
they lead to.

A `ChainSearch` lives as long as its robot. `reset` moves it to a new best (nothing
queued, extended or pending carries over); `root` roots the robot's own chains of k
switches on that best (again on a refresh, or when k grows). Chains are deltas against the
best (swarm/coalition/chains.py); a chain state (delta, last robot = self) is dropped when
the same delta already ended here with at least as many switches left: it cannot reach
anything the earlier one cannot (docs/ks_coal.md says why the guarantee survives it).
"""
from __future__ import annotations

import math
from bisect import bisect_left
from collections import deque
from typing import Any

from swarm.coalition.chains import EMPTY, GainEvaluator
from swarm.coalition.ks_checks import BAD, MAX_CHAIN, own_if_well_formed, own_switch
from swarm.model.problem import IDLE, CoalitionProblem
from swarm.protocol.coalition import Delta

EPS = 1e-9  # an improvement must raise rho by more than this (docs/ks_coal.md)


class ChainSearch:
    """Robot i's chain search. `budget` > 0 bounds the received chains it extends per round
    (the paper's "selected message"): the rest wait in a first-in first-out queue, so a
    round's work is bounded; nothing is dropped, so the search is still complete when the
    queue drains. A chain state (delta, switches left) already extended on the present best
    is skipped when it comes up again, without spending the budget."""

    def __init__(self, index: int, problem: CoalitionProblem, evaluator: GainEvaluator,
                 budget: int = 0) -> None:
        self.i = index
        self.options = problem.options(index)
        self.option_set = frozenset(self.options)
        self.switches = problem.switches
        self.budget = budget
        self.rejected = 0  # received chains dropped as malformed
        self.evaluator = evaluator  # of the best searched on
        # received chains waiting, as [packet's chains, index of the next one]: a packet
        # is queued whole and read lazily, since a new best empties the queue and most
        # queued chains are never taken
        self.queue: deque[list[Any]] = deque()
        self.extended: set[tuple[Delta, int]] = set()
        self.pending: list[tuple[Delta, int, float]] = []  # chains to send
        self.seen: dict[Delta, int] = {}
        self.cand: Delta = EMPTY  # the best improvement found on this root
        self.cand_left = 0  # the candidate chain's switches left after ours
        self.cand_gain = EPS
        self.rooted_round = 0
        self._joins: dict[int, float] = {}
        self._base_task = IDLE

    def reset(self, evaluator: GainEvaluator) -> None:
        """Search on a new best (`evaluator`'s base): what was queued, extended or pending
        was built on the old one."""
        self.evaluator = evaluator
        self.pending = []
        self.queue = deque()
        self.extended = set()

    def root(self, k: int, round_: int) -> None:
        """Root our own chains of `k` switches on the best; the chains pending stay."""
        # what joining each option adds on a chain that leaves it alone, on this base
        self._joins = self.evaluator.joins(self.i, self.options)
        self._base_task = self.evaluator.base_list[self.i]
        self.seen = {}
        self.drop_candidate()
        self.rooted_round = round_
        self.extend(EMPTY, k, 0.0)

    def drop_candidate(self) -> None:
        self.cand, self.cand_gain, self.cand_left = EMPTY, EPS, 0

    def take_pending(self) -> tuple[tuple[Delta, int, float], ...]:
        """The chains to send, which are then no longer pending."""
        out = tuple(self.pending)
        self.pending = []
        return out

    def extend(self, delta: Delta, remaining: int, gain: float,
                own: int | None = None) -> None:
        """Append each of our switches to a chain that may take `remaining` more (eq. 7),
        keep the best resulting assignment (eq. 8), queue the chains that may still grow.

        Leaving our current task costs the same whichever task we switch to, so it is
        computed once; joining a task the delta leaves alone gains the same on every chain
        (`GainEvaluator.joins`); a dominated chain state is skipped before its gain is
        computed. Deltas are sorted by robot with one entry each (`own_switch`), so ours
        is spliced in at its place; `own` is where ours is in `delta` (None: look)."""
        left = remaining - 1
        if self.seen.get(delta, -1) >= left:
            # `delta` already ended here with at least `left` switches left, and every
            # switch of ours on it was produced then, with as many left: all dominated
            return
        self.grow(delta, left, gain, own_switch(delta, self.switches, self.i)
                   if own is None else own)

    def grow(self, delta: Delta, left: int, gain: float, own: int) -> None:
        """`extend` of an undominated chain; `own` is the position of our switch in
        `delta` (-1: none). A chain with one switch left (`left` 0) is `grow_last`'s."""
        if left == 0:
            self.grow_last(delta, gain, own)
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

    def grow_last(self, delta: Delta, gain: float, own: int) -> None:
        """`grow` of a chain with one switch left (a chain's last switch: most of them):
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
        mm = ev.team.divisor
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

    def enqueue(self, chains: Any) -> None:
        """Queue a packet's chains (a tuple of chains; anything else is dropped and counted)."""
        if type(chains) is not tuple:
            self.rejected += 1
        elif chains:
            self.queue.append([chains, 0])

    def take(self, budget: int) -> None:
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
            own = own_if_well_formed(chain, self.switches, self.i)
            if own == BAD:
                self.rejected += 1
                budget -= 1
                continue
            state = (chain[0], chain[1])
            if state in extended:
                continue
            extended.add(state)
            budget -= 1
            self.extend(chain[0], chain[1], chain[2], own)

    def receive(self, chains: Any) -> None:
        """Extend each received chain unless it is dominated (see `extend`) or malformed
        (dropped and counted: the rules of `ks_checks.own_if_well_formed`, here with the
        dominance test between them). The dominance test comes before the check of the
        chain's switches: a dominated chain is dropped whatever it holds, since a delta equal
        to one already extended here adds nothing, and many received chains are. The hot
        path of KS-COAL."""
        if type(chains) is not tuple:
            self.rejected += 1
            return
        seen = self.seen
        switches = self.switches
        i = self.i
        isfinite = math.isfinite
        grow, grow_last = self.grow, self.grow_last
        for chain in chains:
            try:
                delta, remaining, gain = chain
                # `ks_checks.head_ok`, inline (a call per chain is measurable here)
                if not (type(remaining) is int and 0 < remaining <= MAX_CHAIN
                        and type(gain) is float and isfinite(gain) and type(delta) is tuple):
                    self.rejected += 1
                    continue
                if seen.get(delta, -1) >= remaining - 1:
                    continue
                # `ks_checks.own_switch`, inline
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


__all__ = ["EPS", "ChainSearch"]
