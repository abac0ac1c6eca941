"""The lockstep clock's agent: the world server calls every round (`RoundGo`), the agent
answers each (`RoundDone`), so the inbox of round r is exactly what its radio neighbours
sent in round r - 1, as in-process."""
from __future__ import annotations

import logging
import time
from typing import Any

import numpy as np

from agent.base import Agent, Trigger
from agent.link import messages
from swarm.coalition.rounds import quiet
from swarm.errors import SwarmError
from swarm.model.problem import IDLE, CoalitionProblem
from swarm.protocol.codec import encode
from swarm.protocol.messages import EpisodeEnd, RadioPacket, RoundDone, RoundGo, TeamView
from swarm.transport.base import Envelope

log = logging.getLogger("agent")
PACKET_WAIT = 2.0  # seconds a round waits for an announced neighbour's packet


class LockstepAgent(Agent):
    """An agent whose rounds the world server calls."""

    def __init__(self, *args: Any, **kw: Any) -> None:
        super().__init__(*args, **kw)
        self._goes: list[RoundGo] = []  # a RoundGo that overtook its view
        # the world server does not wait for a quiet robot's answer (world_server.clocks)
        self._quiet_rounds = self.algorithm.quiet_when_idle and self.info.radio == "sim"
        self._idle = False  # how the last round left the robot

    def run_forever(self) -> str:
        """Follow the episode until the world server ends it; the reason it ended."""
        self.stats.cpu_setup_s = time.thread_time()
        for msg in messages(self._q, self.timeout, self.drops, self.robot, log, self._decoded):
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

    def _decoded(self, seconds: float) -> None:
        self.stats.cpu_decode_s += seconds

    def _on_view(self, msg: TeamView) -> None:
        super()._on_view(msg)
        self._goes = [g for g in self._goes if g.step >= msg.step]

    def _step(self, msg: TeamView, problem: CoalitionProblem) -> None:
        if msg.trigger < 0:
            self._command(problem.initial)
        else:
            self._start_trigger()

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
        senders = set(go.senders)
        still = self._quiet_rounds and go.round > 1 and quiet(self._idle, tr.neighbour_ids,
                                                               senders)
        inbox = self._inbox(tr, go.round, senders)
        c1 = time.thread_time()
        pkt = tr.robot.step(inbox)
        c2 = time.thread_time()
        self.stats.cpu_receive_s += c1 - c0
        self.stats.cpu_coalition_s += c2 - c1
        before = self.radio.counters.as_dict()
        if pkt is not None:
            # the last round's packets are counted but not sent: a stop follows
            send = self.radio.broadcast if go.round < self.cfg.coordination.rounds \
                else self.radio.withhold
            send(*self._wire(pkt, go.step, go.trigger, go.round))
        packets = self.radio.counters.packets - before["packets"]
        messages = self.radio.counters.messages - before["messages"]
        self.stats.rounds += 1
        self.stats.packets_sent += packets
        self._idle = tr.robot.idle
        if still and pkt is None and not inbox:
            self.stats.quiet_rounds += 1  # the world server takes our last answer again
        else:
            if still:  # not the no-op `quiet` promised: say so, and answer after all
                log.warning("step %d round %d: robot %d was quiet and yet had work",
                            go.step, go.round, self.robot)
            self._answer(go, packets, messages, heard=len(inbox), sent=pkt is not None)
        self.stats.cpu_send_s += time.thread_time() - c2

    def _inbox(self, tr: Trigger, rnd: int, senders: set[int]) -> list[Envelope]:
        """The packets of round rnd - 1 of this trigger, in (sender, seq) order; those of
        later rounds wait; older ones are stale.

        `senders` (from the clock) broadcast in round rnd - 1: the packets of those that
        are our radio neighbours are awaited, up to `PACKET_WAIT` seconds. Zenoh keeps
        each link in order, but a packet and the clock's call travel different routes
        (sender -> router -> us, and sender -> router -> world server -> router -> us), so
        the call can overtake the packet."""
        expect = {s for s in senders if s != self.robot and tr.by_id.get(s) in tr.neighbours} \
            if self.info.radio == "sim" else set()
        now: list[RadioPacket] = []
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

    def _answer(self, go: RoundGo, packets: int, messages: int, heard: int = 0,
                sent: bool = False) -> None:
        tr = self.trigger
        assert tr is not None
        rb = tr.robot
        task = IDLE if rb.own_task == IDLE else tr.problem.tasks[rb.own_task].id
        done = RoundDone(step=go.step, trigger=go.trigger, round=go.round, robot=self.robot,
                         key=rb.key, idle=rb.idle, task=task, sent=sent, packets=packets,
                         messages=messages, heard=heard)
        self._done.put(encode(done))

    def _finish(self, go: RoundGo) -> None:
        tr = self.trigger
        assert tr is not None and self.msg is not None
        by_id = tr.problem.task_by_id
        own = dict(zip(self.msg.ids, go.tasks))
        assign = np.array([by_id.get(own.get(r.id, IDLE), IDLE) for r in tr.problem.robots],
                          dtype=np.int64)
        self.trigger = None
        self._command(assign)
