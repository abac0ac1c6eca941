"""GreedyNE baseline (paper section V.B): distributed best response to a Nash-stable assignment.

Each robot best-responds for the team utility: it takes the option that raises rho most, if
by more than EPS. Concurrent switches of robots that share a task could lower rho, so
switches are mutually excluded as in MGM (Maheswaran, Pearce and Tambe, 2004), over the
neighbourhood *and* the robots sharing a task. Rounds form epochs of `radius` + 1 rounds:
a robot with a positive gain offers it to its neighbours; an offer that beats every
neighbour's (gain, then lower index) becomes a bid, relayed towards the robots capable of
the bid's two tasks; at the epoch's end a bidder switches only if it beats every bid
touching one of its tasks and no switch touching them was announced during the epoch. A
winner announces its switch the same way in the next epoch; each robot keeps a copy of the
assignment from the announcements. `radius` is the most hops between two robots capable of
a common task, so a record reaches everyone it concerns within an epoch. Winners touch
disjoint tasks, so their gains add up exactly and rho only goes up; why the copies are exact
where a winner needs them is in docs/baselines.md.
"""
from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from swarm.coalition.result import SolveResult
from swarm.coalition.rounds import exchange_round
from swarm.coalition.routing import Topology, task_radius
from swarm.model.problem import IDLE, CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.transport.base import Envelope
from swarm.transport.memory import MemoryNetwork

EPS = 1e-9  # a best response must raise rho by more than this (docs/baselines.md)


OFFER, BID, SWITCHED = "offer", "bid", "switched"


@dataclass(frozen=True)
class GneRecord:
    """An offer (to the neighbours), a bid (flooded) or a switch announcement (flooded)."""

    kind: str  # OFFER, BID or SWITCHED
    robot: int
    epoch: int
    old: int  # the robot's task when it offered / before it switched
    new: int  # the task it offers to take / switched to
    gain: float  # the rise of rho the switch brings (0.0 for an announcement)

    @property
    def touched(self) -> frozenset[int]:
        return frozenset((self.old, self.new)) - {IDLE}

    @property
    def priority(self) -> tuple[float, int]:
        """Larger gain first, then the lower robot index."""
        return (self.gain, -self.robot)


@dataclass(frozen=True)
class GnePacket:
    records: tuple[GneRecord, ...]


class GreedyNeRobot:
    """Robot i of distributed GreedyNE. An epoch is `radius` + 1 rounds:
    round 1: announce last epoch's switch, else offer our best response to the neighbours;
    round 2: an offer that beats every neighbour's offer is flooded as a bid;
    then the bids (and announcements) travel up to `radius` hops, and at the next epoch's
    first round each bidder decides."""

    def __init__(self, index: int, problem: CoalitionProblem, team: TeamUtility,
                 initial: np.ndarray, radius: int, topo: Topology) -> None:
        if radius < 1:
            raise ValueError(f"radius must be >= 1, got {radius}")
        self.i = index
        self.problem = problem
        self.topo = topo
        self.options = problem.options(index)
        self.neighbors = frozenset(problem.neighbors[index])
        self.team = team
        self.period = radius + 1  # rounds per epoch
        self.view = np.asarray(initial, dtype=np.int64).copy()  # local copy of the assignment
        self.round = 0
        self.switches = 0
        self._seen: set[tuple[str, int, int]] = set()
        self._heard: list[GneRecord] = []  # offers and bids heard this epoch
        self._locked: set[int] = set()  # tasks touched by switches announced this epoch
        self._offer: GneRecord | None = None
        self._bid: GneRecord | None = None
        self._announce: GneRecord | None = None

    @property
    def own_task(self) -> int:
        return int(self.view[self.i])

    def epoch_of(self, round_: int) -> int:
        """Epoch e is rounds 1 + (e - 1) * period ... e * period."""
        return (round_ - 1) // self.period + 1

    def best_response(self) -> tuple[int, float]:
        """The option raising rho most on this robot's view, and the rise (0.0: stay)."""
        cur = self.own_task
        loss = 0.0
        if cur != IDLE:
            members = self._coalition(cur)
            rest = tuple(r for r in members if r != self.i)
            loss = self.team.f(cur, members) - self.team.f(cur, rest)
        best, best_gain = cur, 0.0
        for m in self.options:
            if m == cur:
                continue
            gain = -loss
            if m != IDLE:
                members = self._coalition(m)
                gain += self.team.f(m, tuple(sorted(members + (self.i,)))) - self.team.f(m, members)
            gain /= self.team.m
            if gain > best_gain:
                best, best_gain = m, gain
        return best, best_gain

    def _coalition(self, m: int) -> tuple[int, ...]:
        return tuple(np.flatnonzero(self.view == m).tolist())

    # ------------------------------------------------------------ one round
    def step(self, inbox: list[Envelope]) -> GnePacket | None:
        self.round += 1
        out = [rec for env in inbox for rec in self._receive(env.payload)]
        phase = (self.round - 1) % self.period
        if phase == 0:
            if self.round > 1:
                self._decide()
            out.extend(self._open_epoch())
        elif phase == 1 and self._offer is not None:
            out.extend(self._bid_if_best())
        return GnePacket(tuple(out)) if out else None

    def _receive(self, pkt: object) -> list[GneRecord]:
        """Take in a packet's new records; return those to relay."""
        if not isinstance(pkt, GnePacket):
            return []
        relay = []
        sent_in = self.epoch_of(self.round - 1)
        for rec in pkt.records:
            key = (rec.kind, rec.robot, rec.epoch)
            if key in self._seen or rec.robot == self.i or rec.epoch != sent_in:
                continue
            self._seen.add(key)
            if rec.kind == SWITCHED:
                self.view[rec.robot] = rec.new
                self._locked |= rec.touched
            else:
                self._heard.append(rec)
            if rec.kind != OFFER and self._on_the_way(rec):
                relay.append(rec)
        return relay

    def _on_the_way(self, rec: GneRecord) -> bool:
        """Relay only on a shortest path from the origin to a robot capable of a task the
        record touches: those (and the origin's neighbours) are all it can matter to."""
        cap = self.problem.capable[:, sorted(rec.touched)].any(axis=1)
        return self.topo.on_shortest_path(rec.robot, self.i, np.flatnonzero(cap))

    def _open_epoch(self) -> list[GneRecord]:
        """This epoch's first record: the announcement of last epoch's switch, else an offer."""
        if self._announce is not None:
            rec, self._announce = self._announce, None
            return [rec]
        target, gain = self.best_response()
        if gain <= EPS:
            return []
        epoch = self.epoch_of(self.round)
        self._offer = GneRecord(OFFER, self.i, epoch, self.own_task, target, gain)
        return [self._offer]

    def _bid_if_best(self) -> list[GneRecord]:
        """Flood our offer as a bid if it beats every neighbour's (no other can switch)."""
        offer, self._offer = self._offer, None
        assert offer is not None
        if any(o.kind == OFFER and o.priority > offer.priority for o in self._heard):
            return []
        self._bid = GneRecord(BID, self.i, offer.epoch, offer.old, offer.new, offer.gain)
        return [self._bid]

    def _decide(self) -> None:
        """Switch if our bid beats every bid touching one of its tasks and no switch touching
        them was announced this epoch (MGM's rule, over shared tasks)."""
        bid, self._bid, self._offer = self._bid, None, None
        if bid is not None and self._wins(bid):
            self.view[self.i] = bid.new
            self.switches += 1
            self._announce = GneRecord(SWITCHED, self.i, self.epoch_of(self.round), bid.old,
                                       bid.new, 0.0)
        self._heard, self._locked = [], set()

    def _wins(self, bid: GneRecord) -> bool:
        if bid.touched & self._locked:
            return False
        return not any(o.kind == BID and o.touched & bid.touched and o.priority > bid.priority
                       for o in self._heard)


# ------------------------------------------------------------------ driver

Observer = Callable[[int, list[GreedyNeRobot]], None]


def run_greedy_ne(problem: CoalitionProblem, rounds: int = 200,
                  initial: np.ndarray | None = None, network: MemoryNetwork | None = None,
                  team: TeamUtility | None = None, radius: int | None = None,
                  observer: Observer | None = None) -> SolveResult:
    """Run distributed GreedyNE for at most `rounds` rounds; stop early once converged.

    Converged: an epoch opened with no bid and no announcement anywhere, so every robot's
    view is exact and no robot can raise rho alone (a Nash-stable, 1-serial-stable
    assignment on a connected graph). `radius` defaults to `task_radius(problem)`;
    `observer(round, robots)` is called after every round (tests, traces).
    """
    team = team or TeamUtility(problem)
    net = network if network is not None else MemoryNetwork(problem.neighbors)
    init = problem.initial if initial is None else np.asarray(initial, dtype=np.int64)
    topo = Topology(problem.neighbors)
    radius = task_radius(problem, topo) if radius is None else radius
    robots = [GreedyNeRobot(i, problem, team, init, radius, topo)
              for i in range(problem.n_robots)]
    start = time.perf_counter()
    history: list[dict[str, float]] = []
    converged = False
    done = 0
    for r in range(1, rounds + 1):
        sent = exchange_round(robots, net, lambda pkt: len(pkt.records))
        done = r
        assign = executed(robots)
        history.append({"round": r, "wall_s": time.perf_counter() - start,
                        "best": team.rho(assign), "utility": team.rho(assign),
                        "messages": net.counters.messages, "packets": net.counters.packets})
        if observer is not None:
            observer(r, robots)
        if (r - 1) % (radius + 1) == 0 and not sent and net.in_flight() == 0:
            converged = True
            break
    assign = executed(robots)
    return SolveResult("greedy_ne", assign, team.rho(assign), net.counters.messages,
                       net.counters.packets, done, converged, _agree(problem, robots, assign),
                       time.perf_counter() - start, history,
                       {"radius": radius, "epochs": robots[0].epoch_of(done) if robots else 0,
                        "switches": sum(rb.switches for rb in robots)})


def _agree(problem: CoalitionProblem, robots: list[GreedyNeRobot], assign: np.ndarray) -> bool:
    """Every robot's copy is right about the coalitions of the tasks it can join, within its
    component: all a robot hears about, and all its best response reads."""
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
