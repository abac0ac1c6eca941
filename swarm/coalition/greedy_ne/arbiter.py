"""A GreedyNE arbiter: the robot that holds some tasks' coalitions exactly and decides
every switch into or out of them."""
from __future__ import annotations

import numpy as np

from swarm.coalition.greedy_ne.plan import ArbiterPlan
from swarm.coalition.greedy_ne.records import (
    EPS,
    TIE,
    Confirm,
    Decision,
    Entry,
    Move,
    Request,
    _share,
)
from swarm.model.problem import IDLE, CoalitionProblem
from swarm.model.team import TeamUtility


class Arbiter:
    """The state an arbiter robot keeps for the tasks it holds (all in its component).

    `members[m]` is task m's coalition once every switch decided so far has taken effect,
    leaving out the *open* split switches (granted, not yet confirmed by their movers):
    each may happen or not, so the coalitions m may have are `members[m]` with any subset of
    `opens[m]` applied. What one round decides takes effect in one round, no earlier than
    the robots moved can hear of it and than what was decided before on the same tasks
    (`horizon[m]`); with `disjoint`, strictly after it, and a round decides at most one
    switch per task: the switches of one round touch disjoint tasks."""

    def __init__(self, at: int, plan: ArbiterPlan, problem: CoalitionProblem, initial: np.ndarray,
                 team: TeamUtility, max_open: int, disjoint: bool) -> None:
        self.at = at
        self.plan = plan
        self.problem = problem
        self.team = team
        self.max_open = max_open
        self.disjoint = disjoint
        self.reach = {m: plan.reach[(m, c)] for m, c in plan.parts[at]}
        self.members = {m: set(np.flatnonzero(initial == m).tolist()) for m in self.reach}
        self.opens: dict[int, list[tuple[int, int, bool]]] = {m: [] for m in self.reach}
        self.horizon = dict.fromkeys(self.reach, 0)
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
        for m in {conf.old, conf.new} & self.reach.keys():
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
            (m,) = req.touched & self.reach.keys()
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
                    or (m != IDLE and m not in self.reach):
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
