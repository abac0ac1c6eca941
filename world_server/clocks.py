"""The world server's coordinators of `swarm.episode.Episode`: its two clocks.

- `LockstepClock`: at a trigger the server calls every coalition round (`RoundGo`),
  waiting for the answers (`RoundDone`) of all but the quiet robots (an idle robot none of
  whose neighbours spoke: its round is a no-op, `swarm.coalition.rounds.quiet`), and
  stops as soon as the agents' answers (`RoundDone`) pass the in-process driver's own stop
  test (`swarm.coalition.rounds.settled`), or after `coordination.rounds`; then it waits
  for every live agent's `VelocityCommand`. Reproducible: one seed gives the episode of
  `swarm sim` with that seed (tests/integration/test_swarm_up.py).
- `RealtimeClock`: the agents pace their rounds on their own wall clocks; the server takes
  the commands that arrived within the step's period and the tasks they report. Steps
  start on a fixed schedule, one every `dt` from the first, so the server's own work
  (physics, the view, the state) shortens the agents' window instead of lengthening the
  period. A live defender without a command of the step when the period ends is counted
  late and keeps its last command, if that was of the step before (a robot executes its
  newest command, one period at most), else stands still.

Both publish the step's `TeamView` to the agents and the `WorldState` to the viewer. A clock
reaches its server only through `ClockHost`, what `world_server.server.WorldServer` offers
it, so the two modules do not import each other.
"""
from __future__ import annotations

import dataclasses
import time
from typing import Any, Protocol

import numpy as np

from swarm.coalition.rounds import quiet, settled
from swarm.config import ScenarioCfg
from swarm.episode import Coordination, Episode
from swarm.model.problem import IDLE, CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.protocol.messages import RoundDone, RoundGo, VelocityCommand
from swarm.world.view import DefenderView
from world_server.liveness import ServerStats


class ClockHost(Protocol):
    """What a clock asks of the world server that runs it."""

    cfg: ScenarioCfg
    ids: np.ndarray  # the defenders' world ids, in order
    stats: ServerStats
    pace: float  # lockstep: steps per wall second at most (0: no limit)
    # lockstep: whether a quiet robot's round is skipped (`swarm.coalition.rounds.quiet`)
    quiet_rounds: bool
    # lockstep: (step, trigger, problem, executed assignment) of the last converged trigger
    last_converged: tuple[int, int, CoalitionProblem, np.ndarray] | None

    @property
    def live(self) -> set[int]: ...  # the defenders whose agents are live now

    def publish_view(self, view: DefenderView, trigger: int,
                     previous: dict[int, int]) -> None: ...

    def publish_state(self, step: int, tasks_by_id: dict[int, int]) -> None: ...

    def senses_early(self) -> None: ...

    def go(self, go: RoundGo) -> None: ...

    def wait_for(self, want: set[int], accept: Any, what: str, live: set[int] | None = None,
                 deadline: float | None = None) -> dict[int, Any]: ...

    def commands_lockstep(self, step: int,
                          members: set[int]) -> dict[int, VelocityCommand]: ...

    def commands_until(self, step: int, members: set[int], end: float,
                       stale: int = 0) -> dict[int, VelocityCommand]: ...


class _Clock:
    """What both clocks do: who is live, publishing the view and the state, commands."""

    def __init__(self, server: ClockHost) -> None:
        self.server = server
        self.tick = 0.0  # monotonic time the step started

    def live(self, step: int) -> np.ndarray | None:
        self.tick = time.monotonic()
        s = self.server
        mask = np.isin(s.ids, sorted(s.live))
        return None if mask.all() else mask

    def begin(self, step: int, view: DefenderView, problem: CoalitionProblem, trigger: int,
              previous: dict[int, int]) -> None:
        self.server.publish_view(view, trigger, previous)

    def end(self, step: int, episode: Episode) -> None:
        self.server.publish_state(step, episode.tasks_by_id)

    def _command_array(self, cmds: dict[int, VelocityCommand]) -> np.ndarray:
        """(D, 2) by defender: the commands received, zero (stand still) for the rest."""
        cmd = np.zeros((len(self.server.ids), 2))
        for r, c in cmds.items():
            cmd[r] = (c.v, c.omega)
        return cmd


class LockstepClock(_Clock):
    def end(self, step: int, episode: Episode) -> None:
        super().end(step, episode)
        pace = self.server.pace
        if pace > 0:  # no faster than `pace` steps/s
            time.sleep(max(0.0, self.tick + 1.0 / pace - time.monotonic()))

    def coordinate(self, step: int, trigger: int, problem: CoalitionProblem,
                   team: TeamUtility) -> Coordination:
        """The lockstep rounds of one trigger; the executed assignment (problem indices)."""
        t0 = time.perf_counter()
        s = self.server
        index = {r.id: i for i, r in enumerate(problem.robots)}
        members = set(index)
        own = {r.id: int(problem.initial[i]) for i, r in enumerate(problem.robots)}

        def done(rnd: int) -> Any:
            return lambda m: m.robot if isinstance(m, RoundDone) and m.step == step \
                and m.trigger == trigger and m.round == rnd else None

        s.go(RoundGo(step=step, trigger=trigger, round=0, stop=False, tasks=(), senders=()))
        s.wait_for(members, done(0), "radio ready")
        rounds, converged, messages, packets = 0, False, 0, 0
        senders: tuple[int, ...] = ()
        near = {r.id: [problem.robots[j].id for j in problem.neighbours[i]]
                for i, r in enumerate(problem.robots)} if s.quiet_rounds else {}
        last: dict[int, RoundDone] = {}  # each robot's answer to the previous round
        for rnd in range(1, s.cfg.coordination.rounds + 1):
            s.go(RoundGo(step=step, trigger=trigger, round=rnd, stop=False, tasks=(),
                         senders=senders))
            # a quiet robot does not answer: its answer would repeat its last, silent
            heard = set(senders)
            still = {r for r, m in last.items() if quiet(m.idle, near[r], heard)} \
                if s.quiet_rounds else set()
            got = s.wait_for(members - still, done(rnd), f"round {rnd}")
            for r in still & s.live:
                got[r] = dataclasses.replace(last[r], round=rnd, sent=False, packets=0,
                                             messages=0, heard=0)
            last = got
            rounds = rnd
            senders = tuple(sorted(r for r, m in got.items() if m.sent))
            sent = 0
            for robot, m in got.items():
                messages += m.messages
                packets += m.packets
                sent += m.packets
                own[robot] = problem.executable(index[robot], m.task)
            converged = len(got) == len(members & s.live) and settled(
                problem, {index[r]: m.key for r, m in got.items()},
                all(m.idle for m in got.values()), sent)
            if converged:
                break
        assign = np.array([own[r.id] for r in problem.robots], dtype=np.int64)
        if converged:  # what the summary gives a checker (swarm.coalition.kss)
            s.last_converged = (step, trigger, problem, assign)
        s.go(RoundGo(step=step, trigger=trigger, round=rounds, stop=True,
                     tasks=tuple(IDLE if a == IDLE else problem.tasks[a].id
                           for a in assign.tolist()), senders=()))
        return Coordination(assign, messages, packets, rounds, converged,
                            time.perf_counter() - t0)

    def act(self, step: int, view: DefenderView, problem: CoalitionProblem,
            assign: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cmds = self.server.commands_lockstep(step, {int(i) for i in view.ids})
        return self._command_array(cmds), assign


class RealtimeClock(_Clock):
    """Step k is due at t0 + k dt (t0: the first step's start); its commands are taken
    until step k + 1 is due. A step that starts a whole period or more behind its time (the
    server itself stalled) starts the schedule again from now, counted in
    `ServerStats.overruns`."""

    def __init__(self, server: ClockHost) -> None:
        super().__init__(server)
        self._due: float | None = None  # when the next step is due (monotonic)
        self._last: dict[int, VelocityCommand] = {}  # robot -> its newest command

    def live(self, step: int) -> np.ndarray | None:
        mask = super().live(step)  # tick: now
        dt = self.server.cfg.world.dt
        if self._due is None or self.tick >= self._due + dt:
            if self._due is not None:
                self.server.stats.overruns += 1
            self._due = self.tick
        self.tick = self._due  # the step's scheduled start (now, or a little before)
        self._due += dt
        return mask

    def begin(self, step: int, view: DefenderView, problem: CoalitionProblem, trigger: int,
              previous: dict[int, int]) -> None:
        super().begin(step, view, problem, trigger, previous)
        self.server.senses_early()

    def coordinate(self, step: int, trigger: int, problem: CoalitionProblem,
                   team: TeamUtility) -> Coordination:
        """Nothing to call: the agents run the trigger's rounds on their own clocks."""
        return Coordination(problem.initial)

    def act(self, step: int, view: DefenderView, problem: CoalitionProblem,
            assign: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        members = {int(i) for i in view.ids}
        got = self.server.commands_until(step, members, self.tick + self.server.cfg.world.dt,
                                         stale=1)
        self._last.update(got)  # of this step or the one before: newer than any kept
        self.server.stats.count_late(sorted(r for r in members & self.server.live
                                            if r not in got or got[r].step < step))
        # a robot with no command of this step keeps its last one for one more period
        cmds = {r: self._last[r] for r in members
                if r in self._last and self._last[r].step >= step - 1}
        return self._command_array(cmds), reported(problem, cmds, assign)


def reported(problem: CoalitionProblem, cmds: dict[int, VelocityCommand],
             fallback: np.ndarray) -> np.ndarray:
    """The assignment the agents say they execute (realtime: there is no round record)."""
    out = fallback.copy()
    for i, r in enumerate(problem.robots):
        c = cmds.get(r.id)
        if c is not None:
            out[i] = problem.executable(i, c.task)
    return out
