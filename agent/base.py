"""One defender robot as a process, what both clocks share: perception -> task list ->
coalition rounds over Zenoh -> motion. The rounds are its clock's: `agent.lockstep` and
`agent.realtime`; `agent.runtime` starts the right one.

An `Agent` is a Zenoh client of its host's router. It learns the run from the world
server's `WorldInfo` (scenario, algorithm, clock), declares its liveliness token, and then
follows the team's shared view (`TeamView`) step by step:

1. perception: the view of the step (the world server's stand-in for a shared map);
2. task list: `problem_from_view`, the very problem `swarm sim` builds;
3. coalition: at a trigger, its own robot of the run's algorithm (its registry entry's
   factory, `swarm.coalition.registry`: built as `solve` builds it), stepped one
   round at a time over its `ZenohRadio`. With `--clock lockstep` the world server calls
   the rounds (`RoundGo`) and the agent answers each (`RoundDone`), so the inbox of round r
   is exactly what its radio neighbours sent in round r - 1, as in-process. With
   `--clock realtime` the agent paces the rounds on its own wall clock;
4. motion: its own goal (`motion_goal`) and unicycle command, sent to the world server.

No torch here (docs/runtime.md: memory); numpy runs single-threaded (`swarm up` sets the
thread variables; set them yourself when you start agents by hand). Malformed or foreign
packets are dropped and counted by the codec and the radio, never raised.
"""
from __future__ import annotations

import logging
import math
import os
import queue
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agent.stats import AgentStats
from swarm.coalition.algorithms import algorithm
from swarm.coalition.registry import Options, Robot
from swarm.config import ScenarioCfg, scenario_from_json
from swarm.errors import SwarmError
from swarm.model.problem import IDLE, CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.protocol import keys
from swarm.protocol.codec import DropCounter, encode
from swarm.protocol.messages import (
    RadioPacket,
    TeamView,
    VelocityCommand,
    WorldInfo,
)
from swarm.protocol.views import from_wire, tasks_of
from swarm.schedule import trigger_seed
from swarm.tasks.build import problem_from_view
from swarm.tasks.motion import motion_goal
from swarm.transport.base import Envelope
from swarm.transport.zenoh import ZenohRadio, declare_token, publisher
from swarm.world.kinematics import goto
from swarm.world.view import DefenderView

log = logging.getLogger("agent")


@dataclass
class Trigger:
    """One coordination in progress."""

    view: TeamView
    problem: CoalitionProblem
    index: int  # this robot's problem index
    robot: Robot
    neighbours: frozenset[int]
    by_id: dict[int, int]  # world id -> problem index
    neighbour_ids: tuple[int, ...]  # the neighbours' world ids, in problem order
    early: list[RadioPacket] = field(default_factory=list)  # of a later round


class Agent:
    """One defender robot (world id `robot`) of the run `info` announces; its clock's
    subclass runs the rounds (`run_forever`, `_step`)."""

    KEEPS_TRIGGER = False  # a trigger's rounds go on over the steps (realtime)
    TRIGGER: type[Trigger] = Trigger  # what a clock keeps of a coordination in progress

    def __init__(self, robot: int, session: Any, info: WorldInfo, *,
                 timeout: float = 60.0, drops: DropCounter | None = None) -> None:
        """`session`: its Zenoh session (closed by `close`, or here if the robot cannot
        join); `info`: the run, as the world server announced it."""
        self.robot, self.run, self.timeout = robot, keys.check_name(info.run, "run id"), timeout
        run = self.run
        self.session = session
        self._q: queue.Queue[bytes | None] = queue.Queue()  # None: a radio packet came
        self.drops = drops if drops is not None else DropCounter()
        self.info = info
        self.cfg: ScenarioCfg = scenario_from_json(self.info.config)
        try:
            self.algorithm = algorithm(self.info.algo)
        except SwarmError:
            self.session.close()
            raise
        if self.algorithm.in_process_only:
            self.session.close()
            raise SwarmError(f"run {run!r} runs {self.info.algo!r}, an algorithm that has no "
                             f"agent (in-process only)")
        self.wire = self.algorithm.wire
        if robot in self.info.swat_ids:
            self.team, comm = "swat", self.cfg.swat
        elif robot in self.info.scout_ids:
            self.team, comm = "scout", self.cfg.scout
        else:
            self.session.close()
            raise SwarmError(f"robot {robot} is not a defender of run {run!r} (SWAT "
                             f"{_span(self.info.swat_ids)}, SCOUT {_span(self.info.scout_ids)})")
        self.turn = comm.turn_rate
        self.stats = AgentStats(robot, self.team, os.getpid())
        self.radio = ZenohRadio(self.session, run=run, team=self.team, robot=robot,
                                position=(0.0, 0.0), radio_range=comm.comm_range,
                                radio=self.info.radio,
                                notify=self._radio_notify())
        self._subs = [self.session.declare_subscriber(k, self._arrive)
                      for k in (keys.team_view(run, self.team), keys.round_go(run, self.team),
                                keys.episode_end(run))]
        self._cmd = publisher(self.session, keys.command(run, self.team, robot))
        self._done = publisher(self.session, keys.round_done(run, self.team, robot))
        self.radio.sync()  # the router has our subscriptions before anyone sees us alive
        self._token = declare_token(self.session, keys.alive(run, self.team, robot))
        self.view: DefenderView | None = None
        self.msg: TeamView | None = None
        self.problem: CoalitionProblem | None = None
        self.trigger: Trigger | None = None

    # ------------------------------------------------------------------ set-up
    def _wire(self, pkt: Any, step: int, trigger: int, rnd: int) -> tuple[RadioPacket, int]:
        """What the radio sends for the robot's packet, and its algorithm messages."""
        assert self.wire is not None  # a robot that sends has a Wire (Algorithm checks)
        return (self.wire.to_wire(pkt, step=step, trigger=trigger, round=rnd),
                self.wire.messages(pkt))

    def _empty(self, p: RadioPacket) -> bool:
        """A packet that says only "my round is done" (a heartbeat)."""
        return self.wire is not None and isinstance(p, self.wire.packet) and self.wire.empty(p)

    def _radio_notify(self) -> Callable[[], None] | None:
        """What the radio calls when a packet arrives (None: nothing; the agent polls)."""
        return None

    def _arrive(self, sample: Any) -> None:
        self._q.put(sample.payload.to_bytes())

    # ------------------------------------------------------------------ views
    def run_forever(self) -> str:
        """Follow the episode until the world server ends it; the reason it ended."""
        raise NotImplementedError

    def _on_view(self, msg: TeamView) -> None:
        t0, c0 = time.perf_counter(), time.thread_time()
        if msg.step < (self.msg.step if self.msg is not None else -1):
            return  # an old view overtaken by a newer one
        self._check_view(msg)
        view = from_wire(msg)
        problem = None  # None: not (or no longer) a member of the team's problem
        if self.robot in msg.ids:
            problem = problem_from_view(view, self.cfg, previous=tasks_of(msg),
                                        skeleton=msg.trigger < 0)
        # nothing above changed our state: a view we cannot use leaves us as we were
        self.msg, self.view, self.problem = msg, view, problem
        if problem is None or not self.KEEPS_TRIGGER:
            self.trigger = None
        self.stats.steps += 1
        self.stats.cpu_view_s += time.thread_time() - c0
        if problem is None:
            return
        index = msg.ids.index(self.robot)
        self.radio.move(msg.pose[index][:2])
        self._step(msg, problem)
        self.stats.step_wall_s += time.perf_counter() - t0

    def _step(self, msg: TeamView, problem: CoalitionProblem) -> None:
        """What the robot does with a view it is a member of (its clock decides)."""
        raise NotImplementedError

    def _check_view(self, msg: TeamView) -> None:
        """ValueError unless the view fits this run (its step, defenders and grids): a
        stray or garbled view must not become the step we follow. (A forged view that fits
        is for access control to stop: docs/deploy.md.)"""
        w = self.cfg.world
        defenders = set(self.info.swat_ids) | set(self.info.scout_ids)
        if not 0 <= msg.step < self.info.steps:
            raise ValueError(f"step {msg.step} is outside the episode (0..{self.info.steps - 1})")
        if not set(msg.ids) <= defenders:
            raise ValueError("it lists robots that are not defenders of this run")
        if msg.size != w.size or len(msg.region_centers) != w.regions ** 2 \
                or msg.grid != math.ceil(w.size / w.cell - 1e-9):
            raise ValueError("its workspace, regions or coverage grid are not this run's")

    def _start_trigger(self) -> None:
        assert self.msg is not None and self.problem is not None
        c0 = time.thread_time()
        p = self.problem
        by_id = p.robot_by_id
        index = by_id[self.robot]
        team = TeamUtility(p)
        assert self.algorithm.robot is not None  # the world server runs agent algorithms only
        rb = self.algorithm.robot(p, index, team, Options(
            k=self.info.k or None, seed=trigger_seed(self.info.seed, self.msg.step),
            budget=self.cfg.coordination.chains_per_round))
        neighbours = frozenset(p.neighbours[index])
        ids = tuple(p.robots[j].id for j in sorted(neighbours))
        self.trigger = self.TRIGGER(self.msg, p, index, rb, neighbours, by_id, ids)
        self.radio.reach(ids)
        self.stats.triggers += 1
        self.stats.cpu_trigger_s += time.thread_time() - c0

    def _packets(self) -> list[RadioPacket]:
        """The coalition packets the radio accepted (it drops, by the problem's radio
        graph, those of robots that are not our neighbours: `reach`)."""
        return [e.payload for e in self.radio.receive()]

    def _envelopes(self, tr: Trigger, packets: list[RadioPacket]) -> list[Envelope]:
        """The packets as the robot's `step` reads them (the algorithm's `Wire.from_wire`):
        from problem indices, in (sender, seq) order. A packet of another algorithm's type
        is dropped and counted."""
        out = []
        for p in sorted(packets, key=lambda q: (q.sender, q.seq)):
            i = tr.by_id.get(p.sender)
            if i is None:  # not a member of this trigger's problem
                self.stats.not_neighbour += 1
                continue
            if self.wire is None or not isinstance(p, self.wire.packet):
                self.stats.bad_messages += 1
                continue
            out.append(Envelope(i, self.wire.from_wire(p), p.messages))
        self.stats.packets_heard += len(out)
        return out

    def _executed(self) -> np.ndarray:
        """What to execute now, over the current problem: the trigger's best, task by task
        id (a robot or task the step's problem no longer has keeps the previous one)."""
        p = self.problem
        tr = self.trigger
        assert p is not None
        if tr is None:
            return p.initial
        best = tr.robot.best
        if tr.problem is p:
            return best
        out = p.initial.copy()
        for i, r in enumerate(p.robots):
            k = tr.by_id.get(r.id)
            if k is None:
                continue
            j = int(best[k])
            jj = IDLE if j == IDLE else p.task_by_id.get(tr.problem.tasks[j].id)
            if jj is not None and (jj == IDLE or p.capable[i, jj]):
                out[i] = jj
        return out

    # ------------------------------------------------------------------ motion
    def _command(self, assign: np.ndarray) -> None:
        view, p, msg = self.view, self.problem, self.msg
        assert view is not None and p is not None and msg is not None
        c0 = time.thread_time()
        d = msg.ids.index(self.robot)
        goal = motion_goal(view, p, assign, self.cfg, self.robot)
        cmd = goto(view.pose[d:d + 1], goal[None], view.speed[d:d + 1],
                   np.array([self.turn]), dt=self.cfg.world.dt)[0]
        i = p.robot_by_id[self.robot]
        task = IDLE if assign[i] == IDLE else p.tasks[int(assign[i])].id
        self._cmd.put(encode(VelocityCommand(step=msg.step, robot=self.robot, v=float(cmd[0]),
                                             omega=float(cmd[1]), task=int(task))))
        self.stats.cpu_motion_s += time.thread_time() - c0

    # ------------------------------------------------------------------ end
    def close(self) -> None:
        if self.session.is_closed():
            return
        self.stats.radio_drops = self.radio.drops.as_dict()
        self.stats.not_neighbour += self.radio.drops["not_neighbour"]
        self.stats.subscriptions_max, self.stats.subscriptions_mean = self.radio.subscriptions
        self.stats.echoes = self.radio.echoes
        t = os.times()
        self.stats.cpu_s = t.user + t.system
        self.stats.cpu_main_s = time.thread_time()
        self.stats.latency_s = list(self.radio.latencies)
        try:
            self._token.undeclare()
            for s in self._subs:
                s.undeclare()
            self.radio.close()
        finally:
            self.session.close()


def _span(ids: tuple[int, ...]) -> str:
    return f"{min(ids)}..{max(ids)}" if ids else "none"


