"""One robot as a process: perception -> task list -> coalition rounds over Zenoh -> motion.

An `Agent` is a Zenoh client of its host's router. It learns the run from the world
server's `WorldInfo` (scenario, algorithm, clock), declares its liveliness token, and then
follows the team's shared view (`TeamView`) step by step:

1. perception: the view of the step (the world server's stand-in for a shared map);
2. task list: `problem_from_view`, the very problem `swarm sim` builds;
3. coalition: at a trigger, its own `KsCoalRobot` (built as `solve` builds it), stepped one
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

import itertools
import json
import logging
import math
import os
import queue
import sys
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agent.link import log_to, messages, world_info
from swarm.coalition import fast_max_sum, greedy_ne
from swarm.coalition.fast_max_sum import FmsPacket, FmsRobot
from swarm.coalition.greedy_ne import GnePacket, GreedyNeRobot
from swarm.coalition.ks_coal import KsCoalRobot, KsPacket
from swarm.coalition.runner import PlanRobot, ks_robot
from swarm.config import ScenarioCfg, scenario_from_json
from swarm.errors import SwarmError
from swarm.launch import settle_gc
from swarm.model.problem import IDLE, CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.protocol import keys
from swarm.protocol.codec import DropCounter, decode, encode
from swarm.protocol.messages import (
    CoalitionPacket,
    EpisodeEnd,
    GreedyPacket,
    RadioPacket,
    RoundDone,
    RoundGo,
    TeamView,
    VelocityCommand,
    WorldInfo,
)
from swarm.protocol.views import from_wire, tasks_of
from swarm.schedule import trigger_seed
from swarm.tasks.build import problem_from_view
from swarm.tasks.motion import motion_goal
from swarm.transport.base import Envelope
from swarm.transport.zenoh import ZenohRadio, client_session, declare_token, publisher
from swarm.world.kinematics import goto
from swarm.world.view import DefenderView

log = logging.getLogger("agent")
PACKET_WAIT = 2.0  # seconds a round waits for an announced neighbour's packet
RADIO_MARK = None  # on the agent's queue (realtime): the radio has a packet
# realtime: a round waits for its neighbours' packets of the previous round at most
# ROUND_WAIT_LATENCIES x the p90 packet latency measured, within [ROUND_WAIT_MIN, the step's
# ROUND_WAIT_MAX_DT share]; a robot settles after SETTLED_ROUNDS quiet rounds
ROUND_WAIT_LATENCIES, ROUND_WAIT_MIN, ROUND_WAIT_MAX_DT = 5.0, 0.01, 1.0
SETTLED_ROUNDS = 2


@dataclass
class AgentStats:
    """What one agent counted over its run (written as JSON with `--stats-dir`)."""

    robot: int
    team: str = ""
    pid: int = 0
    steps: int = 0
    triggers: int = 0
    rounds: int = 0
    packets_sent: int = 0
    packets_heard: int = 0
    stale_packets: int = 0  # of a finished round or trigger: arrived too late to be read
    missing_packets: int = 0  # announced by the clock, not heard within PACKET_WAIT
    # realtime: views skipped because a newer one was already waiting; rounds started on
    # the wait's timeout rather than on every expected neighbour's packet
    views_overtaken: int = 0
    round_timeouts: int = 0
    not_neighbour: int = 0  # heard from a robot the problem's radio graph does not link
    control_drops: int = 0  # control messages that failed to decode
    bad_messages: int = 0  # decoded but not actionable (inconsistent with the run)
    radio_drops: dict[str, int] = field(default_factory=dict)
    latency_s: list[float] = field(default_factory=list)
    step_wall_s: float = 0.0  # view to command, summed (waiting for neighbours included)
    cpu_s: float = 0.0  # process CPU time, user + system
    cpu_main_s: float = 0.0  # of which the main thread (the rest: zenoh's I/O threads)
    # main-thread CPU by phase: the view and the problem built from it, reading the radio
    # (decode and filter), the KS-COAL step, sending (encode and put)
    cpu_view_s: float = 0.0
    cpu_receive_s: float = 0.0
    cpu_coalition_s: float = 0.0
    cpu_send_s: float = 0.0
    # heavy libraries this process had imported at its end: an agent must not pay for
    # torch (NAC runs in numpy, swarm.nac.infer)
    heavy_modules: list[str] = field(default_factory=list)


@dataclass
class _Trigger:
    """One coordination in progress."""

    view: TeamView
    problem: CoalitionProblem
    index: int  # this robot's problem index
    robot: KsCoalRobot | PlanRobot | GreedyNeRobot | FmsRobot
    neighbours: frozenset[int]
    by_id: dict[int, int]  # world id -> problem index
    neighbour_ids: tuple[int, ...]  # the neighbours' world ids, in problem order
    early: list[CoalitionPacket] = field(default_factory=list)  # of a later round
    # realtime (`Agent._realtime_tick`): rounds run so far, when the last one ran, the
    # packets heard since, and per neighbour (world id) the newest round it was heard in
    # and whether that packet was empty (nothing to extend, no new best: settled)
    round: int = 0
    round_at: float = 0.0
    inbox: list[CoalitionPacket] = field(default_factory=list)
    heard: dict[int, int] = field(default_factory=dict)
    quiet: dict[int, bool] = field(default_factory=dict)
    quiet_rounds: int = 0
    active: bool = True  # rounds running (False: settled, until a neighbour wakes it)


class Agent:
    """One defender robot (world id `robot`) of run `run`, a client of `connect`."""

    def __init__(self, robot: int, connect: list[str], run: str, *,
                 timeout: float = 60.0) -> None:
        self.robot, self.run, self.timeout = robot, keys.check_name(run, "run id"), timeout
        self.session = client_session(connect)
        self._q: queue.Queue[bytes | None] = queue.Queue()  # None: a radio packet came
        self.drops = DropCounter()
        self.info = self._world_info()
        self.cfg: ScenarioCfg = scenario_from_json(self.info.config)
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
        realtime = self.info.clock == "realtime"
        self.radio = ZenohRadio(self.session, run=run, team=self.team, robot=robot,
                                position=(0.0, 0.0), radio_range=comm.comm_range,
                                radio=self.info.radio,
                                notify=(lambda: self._q.put(RADIO_MARK)) if realtime else None)
        self._ahead: list[CoalitionPacket] = []  # realtime: of a trigger not seen yet
        self._wait = ROUND_WAIT_MIN  # realtime: how long the next round waits at most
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
        self.trigger: _Trigger | None = None
        self._goes: list[RoundGo] = []  # a RoundGo that overtook its view

    # ------------------------------------------------------------------ set-up
    def _world_info(self) -> WorldInfo:
        return world_info(self.session, self.run, self.timeout, self.drops)

    def _arrive(self, sample: Any) -> None:
        self._q.put(sample.payload.to_bytes())

    # ------------------------------------------------------------------ main loop
    def run_forever(self) -> str:
        """Follow the episode until the world server ends it; the reason it ended."""
        if self.info.clock == "realtime":
            return self._run_realtime()
        for msg in messages(self._q, self.timeout, self.drops, self.robot, log):
            if msg is None:
                self.stats.control_drops += 1
                continue
            if isinstance(msg, EpisodeEnd):
                return msg.reason
            try:
                if isinstance(msg, TeamView):
                    self._on_view(msg)
                elif isinstance(msg, RoundGo):
                    self._goes.append(msg)
                self._run_goes()
            except (SwarmError, ValueError, IndexError, KeyError) as e:
                # well-formed on the wire but not a view or call this robot can act on
                # (e.g. a view from a world server of another scenario): dropped, counted
                self.stats.bad_messages += 1
                log.warning("robot %d: dropped a %s it cannot act on: %s", self.robot,
                            type(msg).__name__, e)
        return "timeout"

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
        if self.info.clock == "lockstep" or problem is None:
            self.trigger = None  # (realtime: a trigger's rounds go on over the steps)
        self._goes = [g for g in self._goes if g.step >= msg.step]
        self.stats.steps += 1
        self.stats.cpu_view_s += time.thread_time() - c0
        if problem is None:
            return
        index = msg.ids.index(self.robot)
        self.radio.move(msg.pose[index][:2])
        if self.info.clock == "realtime":
            if msg.trigger >= 0:
                self._start_trigger()
            self._command(self._executed())
        elif msg.trigger < 0:
            self._command(problem.initial)
        else:
            self._start_trigger()
        self.stats.step_wall_s += time.perf_counter() - t0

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
        p = self.problem
        by_id = {r.id: i for i, r in enumerate(p.robots)}
        index = by_id[self.robot]
        team = TeamUtility(p)
        rb = ks_robot(p, index, self.info.algo, self.info.k or None,
                      trigger_seed(self.info.seed, self.msg.step),
                      self.cfg.coordination.chains_per_round, team)
        neighbours = frozenset(p.neighbors[index])
        ids = tuple(p.robots[j].id for j in sorted(neighbours))
        self.trigger = _Trigger(self.msg, p, index, rb, neighbours, by_id, ids)
        self.radio.reach(ids)
        self.stats.triggers += 1

    # ------------------------------------------------------------------ lockstep rounds
    def _run_goes(self) -> None:
        while self._goes and self.msg is not None:
            go = self._goes[0]
            if go.step > self.msg.step:
                return  # wait for its view
            self._goes.pop(0)
            if go.step < self.msg.step or self.trigger is None \
                    or go.trigger != self.msg.trigger:
                continue
            t0 = time.perf_counter()
            if go.stop:
                self._finish(go)
            elif go.round == 0:
                self.radio.sync()  # listening on the cells of our new position
                self._answer(go, 0, 0)
            else:
                self._round(go)
            self.stats.step_wall_s += time.perf_counter() - t0

    def _round(self, go: RoundGo) -> None:
        tr = self.trigger
        assert tr is not None
        c0 = time.thread_time()
        inbox = self._inbox(tr, go.round, set(go.senders))
        c1 = time.thread_time()
        pkt = tr.robot.step(inbox)
        c2 = time.thread_time()
        self.stats.cpu_receive_s += c1 - c0
        self.stats.cpu_coalition_s += c2 - c1
        before = self.radio.counters.as_dict()
        if pkt is not None:
            self.radio.broadcast(*_wire(pkt, go.step, go.trigger, go.round))
        packets = self.radio.counters.packets - before["packets"]
        messages = self.radio.counters.messages - before["messages"]
        self.stats.rounds += 1
        self.stats.packets_sent += packets
        self._answer(go, packets, messages, heard=len(inbox), sent=pkt is not None)
        self.stats.cpu_send_s += time.thread_time() - c2

    def _inbox(self, tr: _Trigger, rnd: int, senders: set[int]) -> list[Envelope]:
        """The packets of round rnd - 1 of this trigger, in (sender, seq) order; those of
        later rounds wait; older ones are stale.

        `senders` (from the clock) broadcast in round rnd - 1: the packets of those that
        are our radio neighbours are awaited, up to `PACKET_WAIT` seconds. Zenoh keeps
        each link in order, but a packet and the clock's call travel different routes
        (sender -> router -> us, and sender -> router -> world server -> router -> us), so
        the call can overtake the packet."""
        expect = {s for s in senders if s != self.robot and tr.by_id.get(s) in tr.neighbours} \
            if self.info.radio == "sim" else set()
        now: list[CoalitionPacket] = []
        got = tr.early + self._packets()
        tr.early = []
        end = time.monotonic() + PACKET_WAIT
        while True:
            for p in got:
                if p.trigger != tr.view.trigger or p.step != tr.view.step or p.round < rnd - 1:
                    self.stats.stale_packets += 1
                elif p.round >= rnd:
                    tr.early.append(p)
                else:
                    now.append(p)
                    expect.discard(p.sender)
            left = end - time.monotonic()
            if not expect or left <= 0:
                break
            self.radio.wait(min(left, 0.05))
            got = self._packets()
        if expect:
            self.stats.missing_packets += len(expect)
            log.warning("step %d round %d: no packet from neighbours %s within %.1f s",
                        tr.view.step, rnd, sorted(expect), PACKET_WAIT)
        return self._envelopes(tr, now)

    def _packets(self) -> list[CoalitionPacket]:
        """The coalition packets the radio accepted (it drops, by the problem's radio
        graph, those of robots that are not our neighbours: `reach`)."""
        return [e.payload for e in self.radio.receive()]

    def _envelopes(self, tr: _Trigger, packets: list[CoalitionPacket]) -> list[Envelope]:
        """The packets as `KsCoalRobot.step` reads them: from problem indices, in (sender,
        seq) order."""
        out = []
        for p in sorted(packets, key=lambda q: (q.sender, q.seq)):
            i = tr.by_id.get(p.sender)
            if i is None:  # not a member of this trigger's problem
                self.stats.not_neighbour += 1
                continue
            payload: KsPacket | GnePacket | FmsPacket
            if isinstance(p, CoalitionPacket):
                payload = p.ks()
            elif isinstance(p, GreedyPacket):
                payload = greedy_ne.from_wire(p)
            else:
                payload = fast_max_sum.from_wire(p)
            out.append(Envelope(i, payload, p.messages))
        self.stats.packets_heard += len(out)
        return out

    def _answer(self, go: RoundGo, packets: int, messages: int, heard: int = 0,
                sent: bool = False) -> None:
        tr = self.trigger
        assert tr is not None
        rb = tr.robot
        task = IDLE if rb.own_task == IDLE else tr.problem.tasks[rb.own_task].id
        self._done.put(encode(RoundDone(go.step, go.trigger, go.round, self.robot, rb.key,
                                        rb.idle, task, sent, packets, messages,
                                        heard)))

    def _finish(self, go: RoundGo) -> None:
        tr = self.trigger
        assert tr is not None and self.msg is not None
        by_id = {t.id: j for j, t in enumerate(tr.problem.tasks)}
        own = dict(zip(self.msg.ids, go.tasks))
        assign = np.array([by_id.get(own.get(r.id, IDLE), IDLE) for r in tr.problem.robots],
                          dtype=np.int64)
        self.trigger = None
        self._command(assign)

    # ------------------------------------------------------------------ realtime rounds
    def _run_realtime(self) -> str:
        """The realtime loop: views and radio packets as they come; a trigger's rounds run
        when they are due (`_realtime_tick`), over as many steps as they take.

        The robot is anytime: at every view it commands the best it has (the previous
        assignment at a trigger's first step), and again within the step whenever a round
        changes its task. Rounds are complete where the radio allows: round r runs once
        every neighbour still working has been heard in round r - 1, or when the wait
        (a few times the measured packet latency) runs out; a robot whose neighbourhood has
        settled stops until a neighbour has news. A view overtaken by a newer one waiting
        behind it is skipped, so a slow robot catches up instead of falling behind."""
        last = time.monotonic()
        while True:
            tr = self.trigger
            wait = self.timeout if tr is None or not tr.active else self._round_due_in(tr)
            try:
                items = [self._q.get(timeout=max(wait, 0.0))]
            except queue.Empty:
                items = []
            while True:
                try:
                    items.append(self._q.get_nowait())
                except queue.Empty:
                    break
            view: TeamView | None = None
            trigger_view: TeamView | None = None  # the newest trigger view among them
            for data in items:
                if data is RADIO_MARK:
                    continue
                last = time.monotonic()
                msg = decode(data, self.drops)
                if msg is None:
                    self.stats.control_drops += 1
                elif isinstance(msg, EpisodeEnd):
                    return msg.reason
                elif isinstance(msg, TeamView):
                    if view is not None:
                        self.stats.views_overtaken += 1
                    view = msg if view is None or msg.step >= view.step else view
                    if msg.trigger >= 0 and (trigger_view is None
                                             or msg.step >= trigger_view.step):
                        trigger_view = msg
            # an overtaken trigger is still started (its rounds go on over the steps)
            todo = [] if view is None else [view]
            if trigger_view is not None and trigger_view is not view:
                todo.insert(0, trigger_view)
            for v in todo:
                try:
                    self._on_view(v)
                except (SwarmError, ValueError, IndexError, KeyError) as e:
                    self.stats.bad_messages += 1
                    log.warning("robot %d: dropped a view it cannot act on: %s", self.robot, e)
            # nothing from the world server for `timeout` (radio chatter does not count)
            if view is None and time.monotonic() - last >= self.timeout:
                log.warning("robot %d: nothing from the world server for %.0f s; leaving",
                            self.robot, self.timeout)
                return "timeout"
            if self.trigger is not None:
                self._realtime_tick(self.trigger)

    def _round_wait(self) -> float:
        """How long a round waits for its neighbours: ROUND_WAIT_LATENCIES x the p90 of the
        last 200 packet latencies, within [ROUND_WAIT_MIN, ROUND_WAIT_MAX_DT x dt]
        (computed once a round: `_realtime_tick` keeps it in `self._wait`)."""
        recent = sorted(itertools.islice(reversed(self.radio.latencies), 200))
        p90 = recent[int(0.9 * (len(recent) - 1))] if recent else 0.0
        return min(max(ROUND_WAIT_LATENCIES * p90, ROUND_WAIT_MIN),
                   ROUND_WAIT_MAX_DT * self.cfg.world.dt)

    def _round_due_in(self, tr: _Trigger) -> float:
        """Seconds until the next round is due at the latest (its wait runs out)."""
        if tr.round == 0:
            return 0.0
        return tr.round_at + self._wait - time.monotonic()

    def _ready(self, tr: _Trigger) -> bool:
        """Round tr.round + 1 may run: every radio neighbour that was still working when
        last heard has been heard in round tr.round (the first round needs nobody)."""
        if tr.round == 0:
            return True
        return all(tr.quiet.get(n, False) or tr.heard.get(n, 0) >= tr.round
                   for n in tr.neighbour_ids)

    def _realtime_tick(self, tr: _Trigger) -> None:
        """Take the radio's packets for this trigger; run the next round if it is due."""
        c0 = time.thread_time()
        got = tr.early + self._ahead + self._packets()
        tr.early, self._ahead = [], []
        woke = False
        for p in got:
            if (p.step, p.trigger) == (tr.view.step, tr.view.trigger):
                tr.inbox.append(p)
                tr.heard[p.sender] = max(tr.heard.get(p.sender, 0), p.round)
                empty = _empty(p)
                tr.quiet[p.sender] = empty
                woke = woke or not empty
            elif self.msg is not None and p.step > self.msg.step:
                self._ahead.append(p)  # a neighbour already at a trigger we have not seen
            else:
                self.stats.stale_packets += 1
        self.stats.cpu_receive_s += time.thread_time() - c0
        if not tr.active:
            if not woke:
                tr.inbox = []  # heartbeats of settled neighbours: nothing to do
                return
            tr.active, tr.quiet_rounds = True, 0
        if tr.round >= self.cfg.coordination.rounds:
            tr.active = False
            return
        if not self._ready(tr):
            if time.monotonic() < tr.round_at + self._wait:
                return
            self.stats.round_timeouts += 1
        inbox = self._envelopes(tr, tr.inbox)
        news = any(not _empty(p) for p in tr.inbox)
        tr.inbox = []
        c1 = time.thread_time()
        before = tr.robot.own_task
        pkt = tr.robot.step(inbox)
        c2 = time.thread_time()
        self.stats.cpu_coalition_s += c2 - c1
        tr.round += 1
        tr.round_at = time.monotonic()
        self._wait = self._round_wait()
        self.stats.rounds += 1
        if pkt is None and isinstance(tr.robot, KsCoalRobot):
            # a heartbeat: our neighbours learn that our round is done and we have nothing
            pkt = KsPacket(tr.robot.key, tr.robot.best_u, None, ())
        if pkt is not None:
            sent = self.radio.counters.packets
            self.radio.broadcast(*_wire(pkt, tr.view.step, tr.view.trigger, tr.round))
            self.stats.packets_sent += self.radio.counters.packets - sent
        self.stats.cpu_send_s += time.thread_time() - c2
        tr.quiet_rounds = tr.quiet_rounds + 1 if tr.robot.idle and not news else 0
        if tr.quiet_rounds >= SETTLED_ROUNDS or isinstance(tr.robot, PlanRobot):
            tr.active = False
        if tr.robot.own_task != before:
            self._command(self._executed())  # within the step: the world takes the newest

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
        tasks_now = {t.id: j for j, t in enumerate(p.tasks)}
        out = p.initial.copy()
        for i, r in enumerate(p.robots):
            k = tr.by_id.get(r.id)
            if k is None:
                continue
            j = int(best[k])
            jj = IDLE if j == IDLE else tasks_now.get(tr.problem.tasks[j].id)
            if jj is not None and (jj == IDLE or p.capable[i, jj]):
                out[i] = jj
        return out

    # ------------------------------------------------------------------ motion
    def _command(self, assign: np.ndarray) -> None:
        view, p, msg = self.view, self.problem, self.msg
        assert view is not None and p is not None and msg is not None
        d = msg.ids.index(self.robot)
        goal = motion_goal(view, p, assign, self.cfg, self.robot)
        cmd = goto(view.pose[d:d + 1], goal[None], view.speed[d:d + 1],
                   np.array([self.turn]), dt=self.cfg.world.dt)[0]
        i = [r.id for r in p.robots].index(self.robot)
        task = IDLE if assign[i] == IDLE else p.tasks[int(assign[i])].id
        self._cmd.put(encode(VelocityCommand(msg.step, self.robot, float(cmd[0]),
                                             float(cmd[1]), int(task))))

    # ------------------------------------------------------------------ end
    def close(self) -> None:
        if self.session.is_closed():
            return
        self.stats.radio_drops = self.radio.drops.as_dict()
        self.stats.not_neighbour += self.radio.drops["not_neighbour"]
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


def _wire(pkt: KsPacket | GnePacket | FmsPacket, step: int, trigger: int,
          rnd: int) -> tuple[RadioPacket, int]:
    """What the radio sends for an algorithm's packet, and its algorithm messages."""
    if isinstance(pkt, GnePacket):
        return greedy_ne.to_wire(pkt, step=step, trigger=trigger, round=rnd), pkt.size
    if isinstance(pkt, FmsPacket):
        return fast_max_sum.to_wire(pkt, step=step, trigger=trigger,
                                    round=rnd), len(pkt.messages)
    return CoalitionPacket.from_ks(pkt, step=step, trigger=trigger, round=rnd), pkt.messages


def _empty(p: RadioPacket) -> bool:
    """A packet that says only "my round is done": no chain, no best (a KS heartbeat)."""
    return isinstance(p, CoalitionPacket) and not p.chains and p.best is None


def _span(ids: tuple[int, ...]) -> str:
    return f"{min(ids)}..{max(ids)}" if ids else "none"


def single_threaded() -> None:
    """numpy's BLAS starts a thread pool per process unless told not to (docs/runtime.md);
    effective only before numpy is first imported, so `swarm up` sets it for its children."""
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")


def main_process(robot: int, connect: list[str], run: str, timeout: float = 60.0,
                 stats_dir: str | None = None, log_file: str | None = None) -> int:
    """The body of one agent process (`python -m agent` and `swarm up` both call it)."""
    log_to(log_file)
    logging.basicConfig(level=logging.INFO, format=f"agent {robot}: %(message)s", force=True)
    try:
        agent = Agent(robot, connect, run, timeout=timeout)
    except SwarmError as e:
        log.error("%s", e)
        return 2
    if stats_dir is not None:  # who is who, for operators (and tests) that signal one robot
        with open(os.path.join(stats_dir, f"agent-{robot}.pid"), "w") as f:
            f.write(f"{os.getpid()}\n")
    profile = _profiler()
    settle_gc()
    try:
        reason = agent.run_forever()
        log.info("episode ended (%s) after %d steps", reason, agent.stats.steps)
    except KeyboardInterrupt:
        reason = "interrupted"
    finally:
        agent.close()
        if profile is not None:
            profile.disable()
            profile.dump_stats(os.path.join(os.environ["SWARM_PROFILE_DIR"],
                                            f"agent-{robot}.prof"))
        if stats_dir is not None:
            _write_stats(agent.stats, stats_dir)
    return 0 if reason in ("finished", "interrupted") else 1


def _profiler() -> Any:
    """A running cProfile.Profile when SWARM_PROFILE_DIR names a directory (for finding
    where an agent's time goes: docs/runtime.md, "Measured"), else None."""
    if not os.environ.get("SWARM_PROFILE_DIR"):
        return None
    import cProfile

    # the main thread's CPU time: waiting is not work, and process_time would charge the
    # work of Zenoh's threads to whatever the main thread is blocked in
    prof = cProfile.Profile(time.thread_time)
    prof.enable()
    return prof


HEAVY = ("torch", "torch_geometric", "rerun")


def _write_stats(stats: AgentStats, stats_dir: str) -> None:
    stats.heavy_modules = [m for m in HEAVY if m in sys.modules]
    path = os.path.join(stats_dir, f"agent-{stats.robot}.json")
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump({k: (v if not isinstance(v, float) or math.isfinite(v) else None)
                   for k, v in stats.__dict__.items()}, f)
    os.replace(tmp, path)
