"""GreedyNE's records: what robots and arbiters say to each other (requests, confirmations,
decisions), the packet that bundles them, and the constants both sides compare with."""
from __future__ import annotations

from dataclasses import dataclass

from swarm.model.problem import IDLE
from swarm.model.team import TeamUtility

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
    return (team.f(m, after) - team.f(m, before)) / team.divisor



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


Record = Request | Confirm | Decision


@dataclass(frozen=True)
class GnePacket:
    records: tuple[Record, ...]

    @property
    def size(self) -> int:
        return sum(rec.size for rec in self.records)
