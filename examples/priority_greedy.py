"""An algorithm of your own, in one module: "priority greedy", registered and run like the
built-in ones (swarm.coalition.registry).

Each robot waits until every radio neighbour with a lower index has announced its task,
then joins the task (or idle) that gives the highest team utility rho given what it has
heard, announces it in one message and is done. Lower indices choose first, so every
robot speaks once and the team settles in at most as many rounds as the longest chain of
increasing indices in the radio graph. No guarantee beyond that: it is an example of the
plumbing, not a method (docs/baselines.md, "An algorithm of your own").

Run it:

    SWARM_PLUGINS=examples/priority_greedy.py swarm solve examples/problems/three_robots.json --algo priority_greedy
    SWARM_PLUGINS=examples/priority_greedy.py swarm sim --robots 12 --steps 20 --algo priority_greedy
    SWARM_PLUGINS=examples/priority_greedy.py swarm up --robots 12 --steps 20 --algo priority_greedy

`SWARM_PLUGINS` reaches every process `swarm up` starts, so each agent loads this module
too: its robot, its packet and its codec are the same in-process and over Zenoh.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from swarm.coalition.registry import Algorithm, Options, Wire, register
from swarm.coalition.result import SolveResult
from swarm.coalition.rounds import exchange_round
from swarm.model.problem import IDLE, CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.protocol.codec import register_message
from swarm.protocol.messages import RadioHeader
from swarm.transport.base import Envelope
from swarm.transport.memory import MemoryNetwork


@dataclass(frozen=True)
class Choice:
    """What a robot says, once: the task it joined (problem index, or IDLE)."""

    task: int


@register_message
@dataclass(frozen=True, slots=True, kw_only=True)
class ChoicePacket(RadioHeader):
    """A `Choice` on the wire, after the radio's header."""

    TAG: ClassVar[str] = "x_choice"  # a plugin's tags start with x_, clear of the built-ins
    task: int

    @property
    def messages(self) -> int:
        return 1


class PriorityGreedyRobot:
    """One robot of priority greedy: the protocol `swarm.coalition.registry.Robot`."""

    key = 0  # the robots share no best (as max-sum): nothing for a clock to compare

    def __init__(self, index: int, problem: CoalitionProblem, team: TeamUtility) -> None:
        self.i, self.problem, self.team = index, problem, team
        self.view = np.asarray(problem.initial, dtype=np.int64).copy()  # what it has heard
        self.waiting = {j for j in problem.neighbours[index] if j < index}
        self.done = False

    @property
    def best(self) -> np.ndarray:
        return self.view

    @property
    def own_task(self) -> int:
        return int(self.view[self.i])

    @property
    def idle(self) -> bool:
        return self.done

    def step(self, inbox: list[Envelope]) -> Choice | None:
        for env in inbox:
            if isinstance(env.payload, Choice) and 0 <= env.sender < len(self.view):
                self.view[env.sender] = env.payload.task
                self.waiting.discard(env.sender)
        if self.done or self.waiting:
            return None
        best_task, best_u = IDLE, -np.inf
        for task in (IDLE, *self.problem.options(self.i)):
            trial = self.view.copy()
            trial[self.i] = task
            u = self.team.rho(trial)
            if u > best_u:
                best_task, best_u = task, u
        self.view[self.i] = best_task
        self.done = True
        return Choice(best_task)


def _robot(problem: CoalitionProblem, index: int, team: TeamUtility,
           o: Options) -> PriorityGreedyRobot:
    return PriorityGreedyRobot(index, problem, team)


def _solve(problem: CoalitionProblem, team: TeamUtility, o: Options) -> SolveResult:
    net = o.network if o.network is not None else MemoryNetwork(problem.neighbours)
    robots = [PriorityGreedyRobot(i, problem, team) for i in range(problem.n_robots)]
    start, done, converged = time.perf_counter(), 0, False
    for r in range(1, o.rounds + 1):
        exchange_round(robots, net, lambda pkt: 1)
        done = r
        if all(rb.done for rb in robots) and net.in_flight() == 0:
            converged = True
            break
    assign = np.array([rb.own_task for rb in robots], dtype=np.int64)
    return SolveResult("priority_greedy", assign, team.rho(assign), net.counters.messages,
                       net.counters.packets, done, converged, converged,
                       time.perf_counter() - start)


WIRE = Wire(packet=ChoicePacket, messages=lambda pkt: 1,
            to_wire=lambda pkt, *, step, trigger, round: ChoicePacket(
                step=step, trigger=trigger, round=round, task=pkt.task),
            from_wire=lambda packet: Choice(packet.task))

register(Algorithm(name="priority_greedy", help="priority greedy: each robot joins its best task "
                   "once its lower-index neighbours have (an example plugin)",
                   solve=_solve, robot=_robot, wire=WIRE, family="example"), replace=True)
