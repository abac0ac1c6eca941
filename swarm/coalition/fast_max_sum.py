"""FastMaxSum baseline (paper section V.B): max-sum on the robot-task factor graph.

Variables are robots (domain: capable tasks and idle), factors are tasks (f_m over the
robots capable of m). Each factor is hosted by its lowest-index capable robot of a radio
component; variable <-> factor messages between two robots are addressed network messages,
relayed hop by hop along shortest paths; a message between a robot and a factor it hosts
stays on the robot and is free. Messages are one number each (fms_factor.py):

    robot i -> task m:  delta_im = p_im - max(0, max over i's other tasks m' of r_m'i + p_im')
    task m -> robot i:  r_mi (fms_factor.TaskFactor), damped r <- lam r + (1 - lam) r_new

with p_im a tiny seeded preference that breaks ties between interchangeable robots. A
message is sent only when it moved by more than `tol`. Each robot decodes its task as the
argmax of its incoming messages plus preferences (idle scores 0). Converged: a round in
which no robot changed a message and none is in flight.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from swarm.coalition.fms_factor import EXACT_SCOPE, TaskFactor
from swarm.coalition.registry import Wire
from swarm.coalition.result import SolveResult
from swarm.coalition.rounds import exchange_round, island_facts
from swarm.coalition.routing import Topology
from swarm.model.problem import IDLE, CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.protocol.messages import FmsWirePacket
from swarm.transport.base import Envelope
from swarm.transport.memory import MemoryNetwork

TOL = 1e-6  # a message that moved less than this is not re-sent
NOISE = 1e-4  # bound of the tie-breaking preferences, in units of f


@dataclass(frozen=True)
class FmsMessage:
    hop: int  # the robot that takes this message off the air (next on the route)
    dest: int  # robot it is addressed to: the factor's host, or the variable's robot
    task: int
    robot: int  # the variable's robot (sender of a delta, receiver of an r)
    value: float
    to_factor: bool


@dataclass(frozen=True)
class FmsPacket:
    messages: tuple[FmsMessage, ...]


class FmsRobot:
    """Robot i: its variable, the factors it hosts, and a relay for others' messages."""

    def __init__(self, index: int, problem: CoalitionProblem, topo: Topology,
                 hosts: dict[int, int], factors: list[TaskFactor], damping: float = 0.0,
                 tol: float = TOL, preference: np.ndarray | None = None) -> None:
        if not 0.0 <= damping < 1.0:
            raise ValueError(f"damping must be in [0, 1), got {damping}")
        self.i = index
        self.n_robots = problem.n_robots
        self.tasks = problem.robots[index].tasks
        self.topo = topo
        self.hosts = hosts  # task -> the robot hosting its factor (in this component)
        self.damping = damping
        self.tol = tol
        self.r_in = {m: 0.0 for m in self.tasks}  # latest r_mi from each task
        # a tiny unary preference per task breaks the ties between interchangeable robots
        # that leave plain max-sum with every robot idle (docs/baselines.md)
        pref = np.zeros(len(self.tasks)) if preference is None else preference
        self.pref = {m: float(p) for m, p in zip(self.tasks, pref)}
        self._delta_sent = {m: 0.0 for m in self.tasks}  # a factor starts from delta 0
        self.factors = {f.task: _Hosted(f) for f in factors}
        self.changed = False  # whether any message (local or sent) changed this round
        self.transmissions = 0  # hop-by-hop sends of this robot (originated or relayed)

    key = 0  # what a lockstep clock compares (`rounds.agree`): max-sum shares no best

    @property
    def idle(self) -> bool:
        """No message of its own changed this round (relays aside: the clock also needs
        a round with nothing sent)."""
        return not self.changed

    @property
    def best(self) -> np.ndarray:
        """What this robot knows of the assignment: its own decoding, everyone else idle."""
        out = np.full(self.n_robots, IDLE, dtype=np.int64)
        out[self.i] = self.own_task
        return out

    @property
    def own_task(self) -> int:
        """argmax over the options of incoming message plus preference; idle scores 0."""
        best, score = IDLE, 0.0
        for m in self.tasks:
            if self.r_in[m] + self.pref[m] > score:
                best, score = m, self.r_in[m] + self.pref[m]
        return best

    def step(self, inbox: list[Envelope]) -> FmsPacket | None:
        self.changed = False
        out: list[FmsMessage] = []
        for env in inbox:
            if isinstance(env.payload, FmsPacket):
                for msg in env.payload.messages:
                    if msg.hop == self.i:
                        self._take(msg, out)
        self._variable(out)
        for hosted in self.factors.values():
            self._factor(hosted, out)
        self.transmissions += len(out)
        return FmsPacket(tuple(out)) if out else None

    def _take(self, msg: FmsMessage, out: list[FmsMessage]) -> None:
        if msg.dest != self.i:
            out.append(FmsMessage(self.topo.next_hop(self.i, msg.dest), msg.dest, msg.task,
                                  msg.robot, msg.value, msg.to_factor))
        elif msg.to_factor:
            self.factors[msg.task].receive(msg.robot, msg.value)
        else:
            self.r_in[msg.task] = msg.value

    def _send(self, dest: int, task: int, robot: int, value: float, to_factor: bool,
              out: list[FmsMessage]) -> None:
        self.changed = True
        if dest == self.i:  # variable and factor on one robot: no radio
            if to_factor:
                self.factors[task].receive(robot, value)
            else:
                self.r_in[task] = value
            return
        out.append(FmsMessage(self.topo.next_hop(self.i, dest), dest, task, robot, value,
                              to_factor))

    def _variable(self, out: list[FmsMessage]) -> None:
        """delta_im: i's preference for m less its best other option (idle scores 0)."""
        for m in self.tasks:
            other = max((self.r_in[k] + self.pref[k] for k in self.tasks if k != m),
                        default=0.0)
            delta = self.pref[m] - max(0.0, other)
            if abs(delta - self._delta_sent[m]) > self.tol:
                self._delta_sent[m] = delta
                self._send(self.hosts[m], m, self.i, delta, True, out)

    def _factor(self, hosted: _Hosted, out: list[FmsMessage]) -> None:
        if not hosted.dirty:
            return
        fresh = hosted.factor.messages(hosted.delta)
        new = self.damping * hosted.r + (1.0 - self.damping) * fresh
        hosted.r = new
        hosted.dirty = bool(np.any(np.abs(new - fresh) > self.tol))  # damping still moving
        for k, robot in enumerate(hosted.factor.scope.tolist()):
            if abs(new[k] - hosted.sent[k]) > self.tol:
                hosted.sent[k] = new[k]
                self._send(robot, hosted.factor.task, robot, float(new[k]), False, out)


class _Hosted:
    """A factor's state on its host: the deltas received, its r (damped) and what was sent."""

    def __init__(self, factor: TaskFactor) -> None:
        s = len(factor.scope)
        self.factor = factor
        self.pos = {int(r): k for k, r in enumerate(factor.scope)}
        self.delta = np.zeros(s)
        self.r = np.zeros(s)
        self.sent = np.zeros(s)
        self.dirty = True

    def receive(self, robot: int, value: float) -> None:
        self.delta[self.pos[robot]] = value
        self.dirty = True


# ------------------------------------------------------------------ driver

def build_robots(problem: CoalitionProblem, topo: Topology, seed: int = 0,
                 damping: float = 0.0, exact_scope: int = EXACT_SCOPE, tol: float = TOL,
                 noise: float = NOISE, only: int | None = None) -> list[FmsRobot]:
    """One FmsRobot per robot (or only robot `only`); task m's factor per component on its
    lowest capable robot; robot i's preferences drawn in [0, noise) from a generator
    seeded by (seed, i)."""
    comps = problem.components
    hosts: list[dict[int, int]] = [{} for _ in range(problem.n_robots)]
    hosted: list[list[TaskFactor]] = [[] for _ in range(problem.n_robots)]
    for m, task in enumerate(problem.tasks):
        cap = np.flatnonzero(problem.capable[:, m])
        for comp in np.unique(comps[cap]):
            scope = cap[comps[cap] == comp]
            host = int(scope[0])
            if only is None or host == only:
                hosted[host].append(TaskFactor(m, scope, task.utility, exact_scope))
            for r in scope.tolist():
                hosts[r][m] = host
    who = range(problem.n_robots) if only is None else [only]
    return [FmsRobot(i, problem, topo, hosts[i], hosted[i], damping, tol,
                     np.random.default_rng([seed, i]).uniform(0.0, noise,
                                                              len(problem.robots[i].tasks)))
            for i in who]


def fms_robot(problem: CoalitionProblem, index: int, seed: int,
              damping: float) -> FmsRobot:
    """Robot `index` of FastMaxSum built as `run_fast_max_sum` builds it (same hosts, same
    seeded preferences): what one agent process runs at a trigger."""
    return build_robots(problem, Topology(problem.neighbours), seed, damping, only=index)[0]


def to_wire(pkt: FmsPacket, *, step: int, trigger: int, round: int) -> FmsWirePacket:
    """An FmsPacket as the radio carries it (header left for the radio to stamp)."""
    return FmsWirePacket(step=step, trigger=trigger, round=round,
                        values=tuple((m.hop, m.dest, m.task, m.robot, float(m.value),
                                      bool(m.to_factor)) for m in pkt.messages))


def from_wire(msg: FmsWirePacket) -> FmsPacket:
    """The FmsPacket a FmsWirePacket carries."""
    return FmsPacket(tuple(FmsMessage(*v) for v in msg.values))


# how FastMaxSum's packets cross a process boundary (swarm.coalition.registry)
FMS_WIRE = Wire(packet=FmsWirePacket, to_wire=to_wire, from_wire=from_wire,
                messages=lambda pkt: len(pkt.messages))


def run_fast_max_sum(problem: CoalitionProblem, rounds: int = 20, seed: int = 0,
                     network: MemoryNetwork | None = None, team: TeamUtility | None = None,
                     damping: float = 0.0, exact_scope: int = EXACT_SCOPE, tol: float = TOL,
                     noise: float = NOISE) -> SolveResult:
    """Run fast-max-sum for at most `rounds` rounds; stop early once converged.

    Anytime: every round each robot acts on its current decoding; max-sum has no start
    assignment (the problem's `initial` is not used). Robots share no assignment, only
    messages, so `consensus` is reported as reaching a fixed point of them (= converged).
    """
    team = team or TeamUtility(problem)
    net = network if network is not None else MemoryNetwork(problem.neighbours)
    robots = build_robots(problem, Topology(problem.neighbours), seed, damping, exact_scope,
                          tol, noise)
    start = time.perf_counter()
    history: list[dict[str, float]] = []
    converged = False
    done = 0
    for r in range(1, rounds + 1):
        exchange_round(robots, net, lambda pkt: len(pkt.messages))
        done = r
        u = team.rho(executed(robots))
        history.append({"round": r, "wall_s": time.perf_counter() - start, "best": u,
                        "utility": u, "messages": net.counters.messages,
                        "packets": net.counters.packets})
        if not any(rb.changed for rb in robots) and net.in_flight() == 0:
            converged = True
            break
    assign = executed(robots)
    factors = [h.factor for rb in robots for h in rb.factors.values()]
    extra = {"transmissions": sum(rb.transmissions for rb in robots),
             "factor_evaluations": sum(f.evaluations for f in factors),
             "approximate_factors": sum(not f.exact for f in factors), "damping": damping,
             **island_facts(problem, problem.initial, assign, team)}
    return SolveResult("fast_max_sum", assign, team.rho(assign), net.counters.messages,
                       net.counters.packets, done, converged, converged,
                       time.perf_counter() - start, history, extra)


def executed(robots: list[FmsRobot]) -> np.ndarray:
    return np.array([rb.own_task for rb in robots], dtype=np.int64)
