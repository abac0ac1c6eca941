"""The realtime clock's agent: it paces a trigger's rounds on its own wall clock, over as
many steps as they take, and commands the best it has at every view (anytime)."""
from __future__ import annotations

import itertools
import logging
import queue
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agent.base import Agent, Trigger
from swarm.errors import SwarmError
from swarm.model.problem import CoalitionProblem
from swarm.protocol.codec import decode
from swarm.protocol.messages import EpisodeEnd, RadioPacket, TeamView

log = logging.getLogger("agent")
RADIO_MARK = None  # on the agent's queue: the radio has a packet
# a round waits for its neighbours' packets of the previous round at most
# ROUND_WAIT_LATENCIES x the p90 packet latency measured, within [ROUND_WAIT_MIN, the step's
# ROUND_WAIT_MAX_DT share]; a robot settles after SETTLED_ROUNDS quiet rounds
ROUND_WAIT_LATENCIES, ROUND_WAIT_MIN, ROUND_WAIT_MAX_DT = 5.0, 0.01, 1.0
SETTLED_ROUNDS = 2


@dataclass
class RealtimeTrigger(Trigger):
    """A coordination in progress under the realtime clock (`RealtimeAgent._tick`): rounds
    run so far, when the last one ran, the packets heard since, and per neighbour (world id)
    the newest round it was heard in and whether that packet was empty (nothing to extend,
    no new best: settled)."""

    round: int = 0
    round_at: float = 0.0
    inbox: list[RadioPacket] = field(default_factory=list)
    heard: dict[int, int] = field(default_factory=dict)
    quiet: dict[int, bool] = field(default_factory=dict)
    quiet_rounds: int = 0
    active: bool = True  # rounds running (False: settled, until a neighbour wakes it)


class RealtimeAgent(Agent):
    """An agent that runs its rounds when they are due."""

    KEEPS_TRIGGER = True
    TRIGGER = RealtimeTrigger
    trigger: RealtimeTrigger | None

    def __init__(self, *args: Any, **kw: Any) -> None:
        super().__init__(*args, **kw)
        self._ahead: list[RadioPacket] = []  # of a trigger not seen yet
        self._wait = ROUND_WAIT_MIN  # how long the next round waits at most
        # "hold": execute what was executed until the trigger's rounds settle (config.BETWEEN)
        self._hold = self.cfg.coordination.between == "hold"

    def _radio_notify(self) -> Callable[[], None] | None:
        return lambda: self._q.put(RADIO_MARK)

    def _step(self, msg: TeamView, problem: CoalitionProblem) -> None:
        if msg.trigger >= 0:
            self._start_trigger()
        self._command(self._executed())

    def _executed(self) -> np.ndarray:
        """The trigger's best so far (anytime); with `coordination.between = "hold"`, while
        the rounds run, what the robot executed (the view's previous tasks)."""
        if self._hold and self.trigger is not None and self.trigger.active \
                and self.problem is not None:
            return self.problem.initial
        return super()._executed()

    def run_forever(self) -> str:
        """The realtime loop: views and radio packets as they come; a trigger's rounds run
        when they are due (`_tick`), over as many steps as they take.

        The robot is anytime: at every view it commands the best it has (the previous
        assignment at a trigger's first step), and again within the step whenever a round
        changes its task. Rounds are complete where the radio allows: round r runs once
        every neighbour still working has been heard in round r - 1, or when the wait
        (a few times the measured packet latency) runs out; a robot whose neighbourhood has
        settled stops until a neighbour has news. A view overtaken by a newer one waiting
        behind it is skipped, so a slow robot catches up instead of falling behind."""
        self.stats.cpu_setup_s = time.thread_time()
        last = time.monotonic()
        while True:
            items = self._wait_items()
            if any(data is not RADIO_MARK for data in items):
                last = time.monotonic()
            ended, view, trigger_view = self._read(items)
            if ended is not None:
                return ended
            self._act_on(view, trigger_view)
            # nothing from the world server for `timeout` (radio chatter does not count)
            if view is None and time.monotonic() - last >= self.timeout:
                log.warning("robot %d: nothing from the world server for %.0f s; leaving",
                            self.robot, self.timeout)
                return "timeout"
            if self.trigger is not None:
                self._tick(self.trigger)

    def _wait_items(self) -> list[bytes | None]:
        """What is queued, after waiting for the first item until the next round is due
        (or the timeout, with no round running)."""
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
                return items

    def _read(self, items: list[bytes | None]) -> tuple[str | None, TeamView | None,
                                                         TeamView | None]:
        """(the episode's end reason or None, the newest view, the newest trigger view) of
        the queued messages; a view overtaken by a newer one is counted."""
        view: TeamView | None = None
        trigger_view: TeamView | None = None
        for data in items:
            if data is RADIO_MARK:
                continue
            c0 = time.thread_time()
            msg = decode(data, self.drops)
            self.stats.cpu_decode_s += time.thread_time() - c0
            if msg is None:
                self.stats.control_drops += 1
            elif isinstance(msg, EpisodeEnd):
                return msg.reason, None, None
            elif isinstance(msg, TeamView):
                if view is not None:
                    self.stats.views_overtaken += 1
                view = msg if view is None or msg.step >= view.step else view
                if msg.trigger >= 0 and (trigger_view is None or msg.step >= trigger_view.step):
                    trigger_view = msg
        return None, view, trigger_view

    def _act_on(self, view: TeamView | None, trigger_view: TeamView | None) -> None:
        """Take the newest view; an overtaken trigger is still started (its rounds go on
        over the steps). A view the robot cannot act on is dropped and counted."""
        todo = [] if view is None else [view]
        if trigger_view is not None and trigger_view is not view:
            todo.insert(0, trigger_view)
        for v in todo:
            try:
                self._on_view(v)
            except (SwarmError, ValueError, IndexError, KeyError) as e:
                self.stats.bad_messages += 1
                log.warning("robot %d: dropped a view it cannot act on: %s", self.robot, e)

    def _round_wait(self) -> float:
        """How long a round waits for its neighbours: ROUND_WAIT_LATENCIES x the p90 of the
        last 200 packet latencies, within [ROUND_WAIT_MIN, ROUND_WAIT_MAX_DT x dt]
        (computed once a round: `_tick` keeps it in `self._wait`)."""
        recent = sorted(itertools.islice(reversed(self.radio.latencies), 200))
        p90 = recent[int(0.9 * (len(recent) - 1))] if recent else 0.0
        return min(max(ROUND_WAIT_LATENCIES * p90, ROUND_WAIT_MIN),
                   ROUND_WAIT_MAX_DT * self.cfg.world.dt)

    def _round_due_in(self, tr: RealtimeTrigger) -> float:
        """Seconds until the next round is due at the latest (its wait runs out)."""
        if tr.round == 0:
            return 0.0
        return tr.round_at + self._wait - time.monotonic()

    def _ready(self, tr: RealtimeTrigger) -> bool:
        """Round tr.round + 1 may run: every radio neighbour that was still working when
        last heard has been heard in round tr.round (the first round needs nobody)."""
        if tr.round == 0:
            return True
        return all(tr.quiet.get(n, False) or tr.heard.get(n, 0) >= tr.round
                   for n in tr.neighbour_ids)

    def _tick(self, tr: RealtimeTrigger) -> None:
        """`_round_if_due`; a robot that holds (`_executed`) commands its best when its
        rounds settle."""
        active = tr.active
        self._round_if_due(tr)
        if self._hold and active and not tr.active:
            self._command(self._executed())

    def _round_if_due(self, tr: RealtimeTrigger) -> None:
        """Take the radio's packets for this trigger; run the next round if it is due (or
        wake a settled robot whose neighbour has news)."""
        c0 = time.thread_time()
        got = tr.early + self._ahead + self._packets()
        tr.early, self._ahead = [], []
        woke = False
        for p in got:
            if (p.step, p.trigger) == (tr.view.step, tr.view.trigger):
                tr.inbox.append(p)
                tr.heard[p.sender] = max(tr.heard.get(p.sender, 0), p.round)
                empty = self._empty(p)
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
        news = any(not self._empty(p) for p in tr.inbox)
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
        if pkt is None and self.wire is not None and self.wire.heartbeat is not None:
            # a heartbeat: our neighbours learn that our round is done and we have nothing
            pkt = self.wire.heartbeat(tr.robot)
        if pkt is not None:
            sent = self.radio.counters.packets
            # the last round's packet is counted but not sent: no neighbour runs a round after
            send = self.radio.broadcast if tr.round < self.cfg.coordination.rounds \
                else self.radio.withhold
            send(*self._wire(pkt, tr.view.step, tr.view.trigger, tr.round))
            self.stats.packets_sent += self.radio.counters.packets - sent
        self.stats.cpu_send_s += time.thread_time() - c2
        tr.quiet_rounds = tr.quiet_rounds + 1 if tr.robot.idle and not news else 0
        if tr.quiet_rounds >= SETTLED_ROUNDS or not self.algorithm.exchanges:
            tr.active = False
        if tr.robot.own_task != before and not self._hold:
            self._command(self._executed())  # within the step: the world takes the newest
