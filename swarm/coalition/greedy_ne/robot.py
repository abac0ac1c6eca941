"""One GreedyNE robot: its best response, its requests and moves, the arbiter it hosts."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from swarm.coalition.greedy_ne.arbiter import Arbiter
from swarm.coalition.greedy_ne.plan import ArbiterPlan
from swarm.coalition.greedy_ne.records import (
    EPS,
    MAX_OPEN,
    Confirm,
    Decision,
    GnePacket,
    Record,
    Request,
    _share,
)
from swarm.coalition.routing import Topology
from swarm.model.problem import IDLE, CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.transport.base import Envelope


@dataclass
class _Pending:
    """This robot's request, waiting for its arbiters' answers."""

    seq: int
    old: int
    new: int
    exec_round: int  # a split switch: the agreed round; else 0
    dests: tuple[int, ...]  # the arbiter robot(s), lowest index first: asked in that order
    gain: float
    floor: float
    shares: dict[int, float | None] = field(default_factory=dict)  # split: arbiter -> share
    asked_hi: bool = False


class GreedyNeRobot:
    """Robot i of distributed GreedyNE: asks for its best response, arbitrates the tasks the
    plan gives it, relays what travels through it. `view` is its copy of the assignment,
    exact (once the floods are in) on the coalitions of the tasks it can join."""

    def __init__(self, index: int, problem: CoalitionProblem, team: TeamUtility,
                 initial: np.ndarray, plan: ArbiterPlan, max_open: int = MAX_OPEN,
                 disjoint: bool = False) -> None:
        if max_open < 1:
            raise ValueError(f"max_open must be >= 1, got {max_open}")
        self.i = index
        self.team = team
        self.plan = plan
        self.comp = int(problem.components[index])
        self.options = problem.options(index)
        self.view = np.asarray(initial, dtype=np.int64).copy()
        self.stamp = np.zeros(problem.n_robots, dtype=np.int64)  # when view[j] took effect
        self.round = 0
        self.switches = 0
        self.requests = 0
        self.arbiter = (Arbiter(index, plan, problem, self.view, team, max_open, disjoint)
                        if plan.parts.get(index) else None)
        self._pending: _Pending | None = None
        self._move: tuple[int, int] | None = None  # (round it takes effect, new task)
        self._asked = 0  # the round of our last request
        self._seen: set[tuple[int, int]] = set()
        self.owned = any(index in who for who in plan.owned.values())

    key = 0  # what a lockstep clock compares (`rounds.agree`): GreedyNE has no shared best

    @property
    def own_task(self) -> int:
        return int(self.view[self.i])

    @property
    def best(self) -> np.ndarray:
        """The assignment this robot acts on: its view."""
        return self.view

    @property
    def idle(self) -> bool:
        """Nothing left to do (`busy`'s negation, as a lockstep clock reads it)."""
        return not self.busy

    @property
    def busy(self) -> bool:
        """Anything left to do: an open request, a switch to take, an arbiter's work, or a
        rise found this round. A robot that is its own request's arbiter can be asked and
        refused within one round without a message on air; it asks again next round, so
        the round is not quiet (converged must mean that no asking robot found a rise)."""
        return (self._pending is not None or self._move is not None
                or self._asked == self.round
                or (self.arbiter is not None and self.arbiter.busy))

    # ------------------------------------------------------------ best response
    def gains(self) -> list[tuple[int, float]]:
        """(option, rise of rho on this robot's view) for every option but its own task:
        the two tasks' `_share`s, added as an arbiter adds them."""
        cur = self.own_task
        leave = 0.0
        if cur != IDLE:
            members = self._coalition(cur)
            leave = _share(self.team, cur, members, tuple(r for r in members if r != self.i))
        out = []
        for m in self.options:
            if m == cur:
                continue
            join = 0.0
            if m != IDLE:
                members = self._coalition(m)
                join = _share(self.team, m, members, tuple(sorted(members + (self.i,))))
            out.append((m, leave + join))
        return out

    def best_response(self) -> tuple[int, float]:
        """The option raising rho most on this robot's view, and the rise (0.0: stay)."""
        best, best_gain = self.own_task, 0.0
        for m, g in self.gains():
            if g > best_gain:
                best, best_gain = m, g
        return best, best_gain

    def _floor(self, old: int, new: int) -> float:
        """The best rise on our view among the options other than `old` and `new`."""
        return max((g for m, g in self.gains() if m not in (old, new)), default=-np.inf)

    def _coalition(self, m: int) -> tuple[int, ...]:
        return tuple(np.flatnonzero(self.view == m).tolist())

    # ------------------------------------------------------------ one round
    def step(self, inbox: list[Envelope]) -> GnePacket | None:
        self.round += 1
        out: list[Record] = []
        for env in inbox:
            if isinstance(env.payload, GnePacket):
                for rec in env.payload.records:
                    self._take(rec, out)
        self._resolve(out)
        if self._move is not None and self._move[0] == self.round:
            self.view[self.i] = self._move[1]
            self.switches += 1
            self._move = None
        if self._pending is None and self._move is None and not self.owned:
            self._ask(out)
        if self.arbiter is not None:
            dec = self.arbiter.decide(self.round)
            if dec is not None:
                self._seen.add((dec.arbiter, dec.round))
                self._learn(dec)
                if self.plan.audience[self.i] - {self.i}:
                    out.append(dec)
        self._resolve(out)
        return GnePacket(tuple(out)) if out else None

    def _take(self, rec: Record, out: list[Record]) -> None:
        if isinstance(rec, Decision):
            key = (rec.arbiter, rec.round)
            if key in self._seen:
                return
            self._seen.add(key)
            if self.i in self.plan.audience[rec.arbiter]:
                self._learn(rec)
            fwd = self.plan.relayed(rec, self.i)
            if fwd is not None:
                out.append(fwd)
        elif rec.via == self.i:
            if rec.to == self.i:
                self._deliver(rec)
            else:
                out.append(dataclasses.replace(rec, via=self.plan.next_hop(self.i, rec.to)))

    def _deliver(self, rec: Request | Confirm) -> None:
        assert self.arbiter is not None
        if isinstance(rec, Request):
            self.arbiter.receive_request(rec)
        else:
            self.arbiter.receive_confirm(rec)

    def _send(self, rec: Request | Confirm, out: list[Record]) -> None:
        if rec.to == self.i:
            self._deliver(rec)
        else:
            out.append(dataclasses.replace(rec, via=self.plan.next_hop(self.i, rec.to)))

    def _ask(self, out: list[Record]) -> None:
        """Request our best response from the arbiter(s) of the tasks it touches."""
        target, gain = self.best_response()
        if gain <= EPS:
            return
        old = self.own_task
        keys = [(m, self.comp) for m in sorted({old, target} - {IDLE})]
        dests = tuple(sorted({self.plan.owner[k] for k in keys}))
        exec_round = 0
        if len(dests) == 2:  # the second arbiter's answer reaches us in time
            lo, hi = dests
            hi_key = next(k for k in keys if self.plan.owner[k] == hi)
            exec_round = (self.round + 2 * self.plan.hops(self.i, lo) + self.plan.hops(self.i, hi)
                          + self.plan.reach[hi_key])
        held = {m for d in dests for m, _c in self.plan.parts[d]}
        floor = max((g for m, g in self.gains() if m != target and m not in held
                     and not (m == IDLE and len(dests) == 1)), default=-np.inf)
        self.requests += 1
        self._asked = self.round
        self._pending = _Pending(self.requests, old, target, exec_round, dests, gain, floor)
        self._request(dests[0], out)

    def _request(self, dest: int, out: list[Record]) -> None:
        p = self._pending
        assert p is not None
        self._send(Request(self.i, p.old, p.new, p.gain, p.floor, p.exec_round, p.seq, dest,
                           self.i), out)

    def _learn(self, dec: Decision) -> None:
        """Apply an arbiter's decision to our view, and read its answer to our request. A
        robot's switches take effect in strictly increasing rounds, and we may hear of them
        from several arbiters in any order: an entry counts only if it is newer."""
        for j, _old, new, when in dec.admitted + dec.committed:
            if j != self.i and when > self.stamp[j]:
                self.view[j], self.stamp[j] = new, when
        for j, _old, new, when in dec.admitted:
            if j == self.i:  # the answer to our request, or (owned) our arbiter moved us
                self._move = (when, new)
                self._pending = None
        p = self._pending
        if p is None or dec.arbiter not in p.dests:
            return
        if (self.i, p.seq) in dec.denied:
            if p.exec_round:
                p.shares[dec.arbiter] = None
            else:
                self._pending = None
        for j, seq, share in dec.granted:
            if (j, seq) == (self.i, p.seq):
                p.shares[dec.arbiter] = share

    def _resolve(self, out: list[Record]) -> None:
        """A split request: once the first arbiter granted, ask the second; once both
        answered, commit iff both granted and the shares add up to a rise (by more than EPS,
        and no less than our best alternative). Tell the arbiters that granted either way."""
        p = self._pending
        if p is None or not p.exec_round:
            return
        lo, hi = p.dests
        if lo not in p.shares:
            return
        if p.shares[lo] is not None and hi not in p.shares:
            if not p.asked_hi:
                p.asked_hi = True
                self._request(hi, out)
            return
        s_lo, s_hi = p.shares.get(lo), p.shares.get(hi)
        ok = s_lo is not None and s_hi is not None
        if s_lo is not None and s_hi is not None:
            rise = s_lo + s_hi  # as our gain was: leave + join, and addition commutes
            ok = rise > EPS and rise >= self._floor(p.old, p.new)
        for dest in p.dests:
            if p.shares.get(dest) is not None:
                self._send(Confirm(self.i, p.seq, p.old, p.new, p.exec_round, ok, dest, self.i),
                       out)
        if ok:
            self._move = (p.exec_round, p.new)
        self._pending = None


def gne_robot(problem: CoalitionProblem, index: int, team: TeamUtility | None = None,
              mode: str = "cluster") -> GreedyNeRobot:
    """Robot `index` of distributed GreedyNE from the problem's initial assignment, built
    as `run_greedy_ne` builds it (the plan from the capable sets and the radio graph, the
    same on every robot): what one agent process runs at a trigger."""
    team = team or TeamUtility(problem)
    plan = ArbiterPlan(problem, Topology(problem.neighbours), mode)
    return GreedyNeRobot(index, problem, team, problem.initial, plan)
