"""GreedyNE baseline (paper section V.B): best-response dynamics to a Nash-stable assignment.

Every switch is decided by an *arbiter*: a robot that holds the coalitions of some tasks
exactly, because every change to them goes through it. An arbiter serialises what it
decides (largest rise of rho first), each switch evaluated on the coalitions the ones
before it leave, and what it decides in one round takes effect together, so rho only goes
up. A robot all of whose tasks one arbiter holds is moved by it (that arbiter knows all its
best response depends on); any other robot asks for its best response on its copy of the
assignment, and a switch between two tasks of different arbiters takes both: each grants
its share of the rise for an agreed round and the mover commits iff the shares add up to a
rise, the arbiters counting with both outcomes until it says.

Two placements (`mode`): "cluster" (default) gives each set of tasks linked by shared
capable robots one arbiter, at the middle of their robots; no switch then spans two
arbiters and every robot is moved by its arbiter. "task" gives each task its own arbiter
(tasks with the same best spot share it). docs/baselines.md says why both are exact,
terminate and end Nash-stable, what each costs, and how the baseline was given its best
chance.
"""
from __future__ import annotations

import dataclasses
import time
from collections import defaultdict
from collections.abc import Callable, Collection
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from swarm.coalition.result import SolveResult
from swarm.coalition.rounds import exchange_round
from swarm.coalition.routing import Topology
from swarm.model.problem import IDLE, CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.protocol.messages import (
    GreedyPacket,
    WireConfirm,
    WireDecision,
    WireRequest,
)
from swarm.transport.base import Envelope
from swarm.transport.memory import MemoryNetwork

EPS = 1e-9  # a switch must raise rho by more than this (docs/baselines.md)
MODES = ("cluster", "task")
MAX_OPEN = 3  # split switches an arbiter keeps open per task (2**MAX_OPEN coalitions)
TIE = 1e-12  # a split switch's share must not depend on the open ones by more than this

Part = tuple[int, int]  # (task index, radio component label): what one arbiter holds
Move = tuple[int, int, int]  # (robot, old task, new task)
Entry = tuple[int, int, int, int]  # (robot, old task, new task, round it takes effect)


def _share(team: TeamUtility, m: int, before: tuple[int, ...], after: tuple[int, ...]) -> float:
    """Task m's share of a switch's rise of rho: the change of f_m, over M. A switch's rise
    is the share of the task it leaves plus that of the task it joins (0.0 for idle), and
    robots and arbiters compute both, and add them, the same way: a rise is compared with
    rises computed elsewhere (EPS, the floor, a split switch's two shares), and on the same
    coalitions they must agree bit for bit. Else two options of equal value (e.g. two tasks
    on which a robot's partner adds nothing) compare one rounding apart, the arbiter
    refuses an exact copy's best response for falling short of its floor, and the robot
    asks for it again forever. IEEE addition commutes, so two shares added in either order
    give the same rise."""
    return (team.f(m, after) - team.f(m, before)) / team.m


# ------------------------------------------------------------------ records

@dataclass(frozen=True)
class Request:
    """A robot asks an arbiter to let it switch; routed hop by hop along a shortest path
    (`via` relays it next, `to` is the arbiter)."""

    robot: int
    old: int  # the robot's task now
    new: int  # the task (or IDLE) it asks for
    gain: float  # the rise of rho on the robot's view: the priority
    floor: float  # the best rise on its view of an option the arbiter(s) asked do not hold
    exec_round: int  # a split switch (two arbiters): the round it takes effect if made; else 0
    seq: int  # the robot's request number: answers and confirmations name it
    to: int
    via: int

    size = 1

    @property
    def priority(self) -> tuple[float, int]:
        return (self.gain, -self.robot)

    @property
    def touched(self) -> frozenset[int]:
        return frozenset((self.old, self.new)) - {IDLE}


@dataclass(frozen=True)
class Confirm:
    """The mover of a split switch tells both arbiters whether it switches (routed)."""

    robot: int
    seq: int
    old: int
    new: int
    exec_round: int
    committed: bool
    to: int
    via: int

    size = 1


@dataclass(frozen=True)
class Decision:
    """What an arbiter decided in one round, flooded to the robots capable of its tasks.
    Each entry is one message (`size`)."""

    arbiter: int
    round: int
    admitted: tuple[Entry, ...]  # decided switches, serial order
    denied: tuple[tuple[int, int], ...]  # refused requests: (robot, seq)
    granted: tuple[tuple[int, int, float], ...]  # split switches: (robot, seq, our share)
    committed: tuple[Entry, ...]  # split switches confirmed since the last record

    @property
    def size(self) -> int:
        return max(1, len(self.admitted) + len(self.denied) + len(self.granted)
                   + len(self.committed))

    def beyond(self, via: int, plan: Plan) -> Decision | None:
        """The entries `via` relays: switches of a task with capable robots beyond it on a
        shortest path from the arbiter, answers to a robot beyond it (None: nothing). Every
        robot on such a path relays them, so the first copy a robot gets has all it needs."""
        def switch(old: int, new: int) -> bool:
            return any(via in plan.relays.get((self.arbiter, m), ()) for m in (old, new))

        def answer(robot: int) -> bool:
            return plan.toward(self.arbiter, via, robot)

        out = dataclasses.replace(
            self, admitted=tuple(e for e in self.admitted if switch(e[1], e[2])),
            denied=tuple(e for e in self.denied if answer(e[0])),
            granted=tuple(e for e in self.granted if answer(e[0])),
            committed=tuple(e for e in self.committed if switch(e[1], e[2])))
        return out if out.admitted or out.denied or out.granted or out.committed else None


Record = Request | Confirm | Decision


@dataclass(frozen=True)
class GnePacket:
    records: tuple[Record, ...]

    @property
    def size(self) -> int:
        return sum(rec.size for rec in self.records)


# ------------------------------------------------------------------ shared routing facts

class Plan:
    """Who arbitrates each task and how far its word travels. Derived from what every robot
    holds (the capable sets and the routing layer's hop distances), so every robot would
    compute the same plan; it is built once and shared, as the routing table is.

    A task's *part* is the task within one radio component. "cluster": parts of one
    component linked (transitively) by a robot capable of both form a cluster, held by the
    robot of the component nearest, in the worst case, to the robots capable of its tasks
    (ties: lowest index). "task": each part alone, largest capable set first, at its own
    best spot, or at an arbiter already placed there that shares robots with it. `delta`
    (>= 1) is the most hops from a part's arbiter to a robot capable of it: a record from
    the arbiter reaches them all within that many rounds. `audience[a]` are the robots
    capable of one of arbiter a's tasks, `owned[a]` those all of whose tasks a holds, and
    `relays[(a, m)]` the robots on a shortest path from a to a robot capable of task m
    beyond them: a relay forwards of a decision only the entries that matter beyond it
    (`Decision.beyond`)."""

    def __init__(self, problem: CoalitionProblem, topo: Topology, mode: str = "cluster") -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        self.topo = topo
        self.owner: dict[Part, int] = {}
        self.delta: dict[Part, int] = {}
        self.parts: dict[int, list[Part]] = defaultdict(list)
        comps = problem.components
        d = topo.dist
        capable: dict[Part, frozenset[int]] = {}
        for m in range(problem.n_tasks):
            cap = np.flatnonzero(problem.capable[:, m])
            for c in sorted(set(comps[cap].tolist())):
                capable[(m, int(c))] = frozenset(cap[comps[cap] == c].tolist())
        crowd: dict[int, set[int]] = defaultdict(set)  # arbiter -> robots capable of its tasks

        def place(keys: list[Part], a: int) -> None:
            for key in keys:
                self.owner[key] = a
                self.delta[key] = max(1, int(d[a, sorted(capable[key])].max()))
                self.parts[a].append(key)
                crowd[a].update(capable[key])

        def spots(key: Part, who: frozenset[int]) -> tuple[np.ndarray, np.ndarray]:
            pool = np.flatnonzero(comps == key[1])
            return pool, d[np.ix_(pool, np.array(sorted(who), dtype=np.int64))].max(axis=1)

        if mode == "cluster":
            for keys in _clusters(capable):
                pool, ecc = spots(keys[0], frozenset().union(*(capable[k] for k in keys)))
                place(keys, int(pool[int(np.argmin(ecc))]))
        else:
            for key in sorted(capable, key=lambda k: (-len(capable[k]), k)):
                pool, ecc = spots(key, capable[key])
                best = ecc.min()
                at = dict(zip(pool.tolist(), ecc.tolist()))
                hosts = [a for a in crowd if at.get(a) == best and crowd[a] & capable[key]]
                a = (min(hosts, key=lambda h: (-len(crowd[h] & capable[key]), h)) if hosts
                     else int(pool[int(np.argmin(ecc))]))
                place([key], a)
        self.owned: dict[int, frozenset[int]] = defaultdict(frozenset)
        for i, robot in enumerate(problem.robots):
            owners = {self.owner[(m, int(comps[i]))] for m in robot.tasks}
            if len(owners) == 1:
                (a,) = owners
                self.owned[a] = self.owned[a] | {i}
        self.audience: dict[int, frozenset[int]] = {a: frozenset(w) for a, w in crowd.items()}
        self.relays: dict[tuple[int, int], frozenset[int]] = {}  # (arbiter, task) -> relays
        for key, a in self.owner.items():
            self.relays[(a, key[0])] = self._beyond(a, capable[key])

    def _beyond(self, a: int, targets: Collection[int]) -> frozenset[int]:
        """The robots other than a on a shortest path from a to one of `targets` beyond
        them: those that relay a record from a meant for the targets."""
        d = self.topo.dist
        aim = np.array(sorted(targets), dtype=np.int64)
        pool = np.flatnonzero(d[a] >= 0)
        da, reach = d[a, pool], d[a, aim]
        on = ((reach[None, :] > da[:, None])
              & (da[:, None] + d[np.ix_(pool, aim)] == reach[None, :])).any(axis=1)
        return frozenset(pool[on].tolist()) - {a}

    def toward(self, a: int, via: int, robot: int) -> bool:
        """Whether `via` lies on a shortest path from a to `robot`, short of it."""
        d = self.topo.dist
        return bool(d[a, robot] > d[a, via] >= 0 and d[a, via] + d[via, robot] == d[a, robot])

    def next_hop(self, src: int, dst: int) -> int:
        return self.topo.next_hop(src, dst)

    def hops(self, src: int, dst: int) -> int:
        return int(self.topo.dist[src, dst])


def _clusters(capable: dict[Part, frozenset[int]]) -> list[list[Part]]:
    """Parts of one component linked, transitively, by a robot capable of both."""
    keys = sorted(capable)
    root = {k: k for k in keys}

    def find(k: Part) -> Part:
        while root[k] != k:
            root[k] = root[root[k]]
            k = root[k]
        return k

    seen: dict[tuple[int, int], Part] = {}  # (robot, component) -> a part it is capable of
    for k in keys:
        for i in capable[k]:
            other = seen.setdefault((i, k[1]), k)
            root[find(other)] = find(k)
    groups: dict[Part, list[Part]] = defaultdict(list)
    for k in keys:
        groups[find(k)].append(k)
    return sorted(groups.values())


# ------------------------------------------------------------------ an arbiter

class Arbiter:
    """The state an arbiter robot keeps for the tasks it holds (all in its component).

    `members[m]` is task m's coalition once every switch decided so far has taken effect,
    leaving out the *open* split switches (granted, not yet confirmed by their movers):
    each may happen or not, so the coalitions m may have are `members[m]` with any subset of
    `opens[m]` applied. What one round decides takes effect in one round, no earlier than
    the robots moved can hear of it and than what was decided before on the same tasks
    (`horizon[m]`); with `disjoint`, strictly after it, and a round decides at most one
    switch per task: the switches of one round touch disjoint tasks."""

    def __init__(self, at: int, plan: Plan, problem: CoalitionProblem, initial: np.ndarray,
                 team: TeamUtility, max_open: int, disjoint: bool) -> None:
        self.at = at
        self.plan = plan
        self.problem = problem
        self.team = team
        self.max_open = max_open
        self.disjoint = disjoint
        self.delta = {m: plan.delta[(m, c)] for m, c in plan.parts[at]}
        self.members = {m: set(np.flatnonzero(initial == m).tolist()) for m in self.delta}
        self.opens: dict[int, list[tuple[int, int, bool]]] = {m: [] for m in self.delta}
        self.horizon = dict.fromkeys(self.delta, 0)
        self.arrived: list[Request] = []  # decided in the round they arrive
        self.committed: list[Entry] = []  # confirmed split switches, not yet flooded
        self.owned = sorted(plan.owned.get(at, frozenset()))
        self.task_of = {i: int(initial[i]) for i in self.owned}  # after the decided switches
        self.settle = dict.fromkeys(self.owned, 0)  # when an owned robot's last switch is done
        self.decisions = 0
        self._now = 0

    @property
    def busy(self) -> bool:
        return bool(self.arrived or self.committed or any(self.opens.values())
                    or any(t > self._now for t in self.settle.values()))

    def receive_request(self, req: Request) -> None:
        self.arrived.append(req)

    def receive_confirm(self, conf: Confirm) -> None:
        """The mover's word on its split switch: close it, applying it if it happens."""
        for m in {conf.old, conf.new} & self.delta.keys():
            for k, (robot, seq, joins) in enumerate(self.opens[m]):
                if (robot, seq) == (conf.robot, conf.seq):
                    del self.opens[m][k]
                    if conf.committed:
                        _apply(self.members[m], robot, joins)
                        self.committed.append((conf.robot, conf.old, conf.new,
                                               conf.exec_round))
                    break

    def decide(self, now: int) -> Decision | None:
        """This round's decisions, in their serial order: first the split requests that
        arrived (largest rise first; granted while fewer than `max_open` are open on the
        task, the open ones do not change the share and nothing decided takes effect after
        the switch's round), then the other requests (largest rise first: the robot's best
        switch among those held here, if it raises rho by more than EPS and by at least its
        floor), then the owned robots (the best switch among them, again and again, while
        one raises rho by more than EPS). A switch's rise is its least over the coalitions
        its tasks may have."""
        self._now = now
        step = int(self.disjoint)
        denied: list[tuple[int, int]] = []
        granted: list[tuple[int, int, float]] = []
        reqs = sorted(self.arrived, key=lambda q: q.priority, reverse=True)
        self.arrived = []
        for req in (q for q in reqs if q.exec_round):
            (m,) = req.touched & self.delta.keys()
            low, high = self._rises(m, req.robot, req.new == m)
            if (len(self.opens[m]) >= self.max_open or high - low > TIE
                    or req.exec_round < self.horizon[m] + step):
                denied.append((req.robot, req.seq))
                continue
            granted.append((req.robot, req.seq, low))
            self.opens[m].append((req.robot, req.seq, req.new == m))
            self.horizon[m] = req.exec_round
        serial: list[Move] = []
        busy: set[int] = set()  # disjoint: tasks this round's switches touch
        for req in (q for q in reqs if not q.exec_round):
            new, rise = self._best_response(req.robot, req.old, busy)
            if rise > EPS and rise >= req.floor:
                serial.append(self._apply_switch(req.robot, req.old, new, busy))
            else:
                denied.append((req.robot, req.seq))
        serial += self._move_owned(now, busy)
        admitted = self._schedule(now, serial, step)
        committed, self.committed = self.committed, []
        if not (admitted or denied or granted or committed):
            return None
        self.decisions += 1
        return Decision(self.at, now, tuple(admitted), tuple(denied), tuple(granted),
                        tuple(committed))

    def _apply_switch(self, robot: int, old: int, new: int, busy: set[int]) -> Move:
        for m in {old, new} - {IDLE}:
            _apply(self.members[m], robot, new == m)
            if self.disjoint:
                busy.add(m)
        if robot in self.task_of:
            self.task_of[robot] = new
        return (robot, old, new)

    def _move_owned(self, now: int, busy: set[int]) -> list[Move]:
        """Greedy best response over the owned robots whose last switch is done: the
        largest rise first, one switch at a time, each on the coalitions the ones before it
        leave (with `disjoint`, each robot and task once)."""
        out: list[Move] = []
        free = [i for i in self.owned if self.settle[i] <= now]
        best: dict[int, tuple[int, float]] = {}
        while free:
            for i in free:
                if i not in best:
                    best[i] = self._best_response(i, self.task_of[i], busy)
            i = max(free, key=lambda j: (best[j][1], -j))
            new, rise = best[i]
            if rise <= EPS:
                break
            old = self.task_of[i]
            out.append(self._apply_switch(i, old, new, busy))
            if self.disjoint:
                free.remove(i)
            stale = {old, new} - {IDLE}
            for j in list(best):
                if j == i or any(self.problem.capable[j, m] for m in stale):
                    del best[j]
        return out

    def _schedule(self, now: int, serial: list[Move], step: int) -> list[Entry]:
        """When this round's switches take effect (all in one round), as net switches."""
        if not serial:
            return []
        first: dict[int, int] = {}
        last: dict[int, int] = {}
        for robot, old, new in serial:
            first.setdefault(robot, old)
            last[robot] = new
        tasks = {m for _r, old, new in serial for m in (old, new) if m != IDLE}
        hear = max(max(1, self.plan.hops(self.at, r)) for r in first)
        when = max([now + hear] + [self.horizon[m] + step for m in tasks])
        for m in tasks:
            self.horizon[m] = when
        out = []
        for robot, old in first.items():
            if robot in self.settle:
                self.settle[robot] = when
            if last[robot] != old:
                out.append((robot, old, last[robot], when))
        return out

    def _best_response(self, robot: int, old: int, busy: set[int]) -> tuple[int, float]:
        """The robot's best switch among those held here (its tasks held here, and idle if
        it leaves a task held here), and its least rise over the coalitions they may have;
        with `disjoint`, none touching a task in `busy`."""
        if old in busy:
            return old, -np.inf
        leave = 0.0 if old == IDLE else self._rises(old, robot, False)[0]
        best, best_rise = old, -np.inf
        for m in self.problem.options(robot):
            if m == old or (m == IDLE and old == IDLE) or m in busy \
                    or (m != IDLE and m not in self.delta):
                continue
            rise = leave + (0.0 if m == IDLE else self._rises(m, robot, True)[0])
            if rise > best_rise:
                best, best_rise = m, rise
        return best, best_rise

    def _rises(self, m: int, robot: int, joins: bool) -> tuple[float, float]:
        """The least and the largest rise of rho that `robot` joining (leaving) task m
        brings (task m's `_share`), over the coalitions m may have: members[m] with any
        subset of the open switches applied."""
        bases = [self.members[m]]
        for other, _seq, other_joins in self.opens[m]:
            more = []
            for base in bases:
                b = set(base)
                _apply(b, other, other_joins)
                more.append(b)
            bases += more
        rises = []
        for base in bases:
            after = base | {robot} if joins else base - {robot}
            rises.append(_share(self.team, m, tuple(sorted(base)), tuple(sorted(after))))
        return min(rises), max(rises)


def _apply(members: set[int], robot: int, joins: bool) -> None:
    if joins:
        members.add(robot)
    else:
        members.discard(robot)


# ------------------------------------------------------------------ a robot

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
                 initial: np.ndarray, plan: Plan, max_open: int = MAX_OPEN,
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
            fwd = rec.beyond(self.i, self.plan)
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
                          + self.plan.delta[hi_key])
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


# ------------------------------------------------------------------ on the wire

def to_wire(pkt: GnePacket, *, step: int, trigger: int, round: int) -> GreedyPacket:
    """A GnePacket as the radio carries it between agents (the header left blank for the
    radio to stamp); `from_wire` gives it back equal."""
    kinds: list[int] = []
    requests: list[WireRequest] = []
    confirms: list[WireConfirm] = []
    decisions: list[WireDecision] = []
    for rec in pkt.records:
        if isinstance(rec, Request):
            kinds.append(0)
            requests.append((rec.robot, rec.old, rec.new, float(rec.gain),
                             float(rec.floor) if np.isfinite(rec.floor) else None,
                             rec.exec_round, rec.seq, rec.to, rec.via))
        elif isinstance(rec, Confirm):
            kinds.append(1)
            confirms.append((rec.robot, rec.seq, rec.old, rec.new, rec.exec_round,
                             bool(rec.committed), rec.to, rec.via))
        else:
            kinds.append(2)
            decisions.append((rec.arbiter, rec.round, _entries(rec.admitted),
                              tuple((int(a), int(b)) for a, b in rec.denied),
                              tuple((int(a), int(b), float(c)) for a, b, c in rec.granted),
                              _entries(rec.committed)))
    return GreedyPacket("", "", step, trigger, round, -1, -1, 0.0, (0, 0), (0.0, 0.0),
                        tuple(kinds), tuple(requests), tuple(confirms), tuple(decisions),
                        pkt.size)


def from_wire(msg: GreedyPacket) -> GnePacket:
    """The GnePacket a GreedyPacket carries (what `GreedyNeRobot.step` reads)."""
    queues = ([Request(*r[:4], -np.inf if r[4] is None else r[4], *r[5:])
               for r in msg.requests],
              [Confirm(*c) for c in msg.confirms],
              [Decision(d[0], d[1], _entries(d[2]), tuple(d[3]), tuple(d[4]), _entries(d[5]))
               for d in msg.decisions])
    taken = [0, 0, 0]
    records: list[Record] = []
    for k in msg.kinds:
        records.append(queues[k][taken[k]])
        taken[k] += 1
    return GnePacket(tuple(records))


def _entries(entries: tuple[Any, ...]) -> tuple[Entry, ...]:
    return tuple((int(a), int(b), int(c), int(d)) for a, b, c, d in entries)


def gne_robot(problem: CoalitionProblem, index: int, team: TeamUtility | None = None,
              mode: str = "cluster") -> GreedyNeRobot:
    """Robot `index` of distributed GreedyNE from the problem's initial assignment, built
    as `run_greedy_ne` builds it (the plan from the capable sets and the radio graph, the
    same on every robot): what one agent process runs at a trigger."""
    team = team or TeamUtility(problem)
    plan = Plan(problem, Topology(problem.neighbors), mode)
    return GreedyNeRobot(index, problem, team, problem.initial, plan)


# ------------------------------------------------------------------ driver

Observer = Callable[[int, list[GreedyNeRobot]], None]


def run_greedy_ne(problem: CoalitionProblem, rounds: int = 200,
                  initial: np.ndarray | None = None, network: MemoryNetwork | None = None,
                  team: TeamUtility | None = None, observer: Observer | None = None,
                  mode: str = "cluster", max_open: int = MAX_OPEN,
                  disjoint: bool = False) -> SolveResult:
    """Run distributed GreedyNE for at most `rounds` rounds; stop early once converged.

    Converged: a round in which nobody sent anything, nothing is in flight and no robot has
    a request, a switch or an arbiter's decision outstanding. Then every robot's view is
    exact on its tasks and it found no rise there: the executed assignment is Nash-stable
    (1-serial stable) in each radio component. `mode`: the arbiters' placement (`Plan`);
    `disjoint`: the switches of one round touch disjoint tasks (`Arbiter`); `max_open`: see
    `Arbiter`. `observer(round, robots)` is called after every round (tests, traces).
    """
    team = team or TeamUtility(problem)
    net = network if network is not None else MemoryNetwork(problem.neighbors)
    init = problem.initial if initial is None else np.asarray(initial, dtype=np.int64)
    plan = Plan(problem, Topology(problem.neighbors), mode)
    robots = [GreedyNeRobot(i, problem, team, init, plan, max_open, disjoint)
              for i in range(problem.n_robots)]
    start = time.perf_counter()
    history: list[dict[str, float]] = []
    converged = False
    done = 0
    for r in range(1, rounds + 1):
        sent = exchange_round(robots, net, lambda pkt: pkt.size)
        done = r
        u = team.rho(executed(robots))
        history.append({"round": r, "wall_s": time.perf_counter() - start, "best": u,
                        "utility": u, "messages": net.counters.messages,
                        "packets": net.counters.packets})
        if observer is not None:
            observer(r, robots)
        if not sent and net.in_flight() == 0 and not any(rb.busy for rb in robots):
            converged = True
            break
    assign = executed(robots)
    arbiters = [rb.arbiter for rb in robots if rb.arbiter is not None]
    return SolveResult("greedy_ne", assign, team.rho(assign), net.counters.messages,
                       net.counters.packets, done, converged, _agree(problem, robots, assign),
                       time.perf_counter() - start, history,
                       {"mode": mode, "switches": sum(rb.switches for rb in robots),
                        "arbiters": len(arbiters),
                        "max_delta": max(plan.delta.values(), default=0),
                        "decisions": sum(a.decisions for a in arbiters)})


def _agree(problem: CoalitionProblem, robots: list[GreedyNeRobot], assign: np.ndarray) -> bool:
    """Every robot's copy is right about the coalitions of the tasks it can join, within its
    component: all it hears about, and all its best response reads."""
    comps = problem.components
    for rb in robots:
        mine = comps == comps[rb.i]
        for m in rb.options:
            if m != IDLE and not np.array_equal(mine & (rb.view == m), mine & (assign == m)):
                return False
    return True


def executed(robots: list[GreedyNeRobot]) -> np.ndarray:
    """What the team does: each robot's own task."""
    return np.array([rb.own_task for rb in robots], dtype=np.int64)
