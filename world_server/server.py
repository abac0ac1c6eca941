"""The world server: owns the simulated world, the team's shared knowledge and the clock.

Each step it
1. senses for the live defenders (`World.observe`, restricted to robots whose agent holds
   a liveliness token) and updates the team's knowledge (`Knowledge`: coverage,
   detections, the online GMM; the simulation's stand-in for a shared map, so the heavy
   estimator runs in one process, DESIGN section 7);
2. publishes that knowledge as a `TeamView` per team and each robot's own
   `RobotObservation`;
3. at a coordination trigger, with `--clock lockstep`, calls the coalition rounds
   (`RoundGo`): round 0 lets every agent take its place on the radio, rounds 1.. are
   KS-COAL rounds, and it stops as soon as the round's answers (`RoundDone`) say the
   team has converged, by the in-process driver's own test (same keys within each radio
   component, every robot idle, nothing in flight), or after `coordination.rounds`;
4. waits for every live agent's `VelocityCommand` (lockstep; `--clock realtime` takes
   what arrived within the step's wall-clock period), steps the world and publishes the
   `WorldState` for the viewer bridge.

A robot whose agent disappears (its token goes) leaves the team's problem from the next
step on; its body stays where it stopped. An agent that misses a deadline is logged by id
and counted as late; the step goes on without it. So one seed with `--clock lockstep`
gives the same episode as `swarm sim` with that seed (tests/integration/test_swarm_up.py).
"""
from __future__ import annotations

import json
import logging
import os
import queue
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from swarm.coalition.algorithms import KS_FAMILY
from swarm.coalition.runner import agree
from swarm.config import ScenarioCfg, scenario_to_json
from swarm.episode import EpisodeResult
from swarm.errors import SwarmError
from swarm.model.problem import IDLE, CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.protocol import keys
from swarm.protocol.codec import DropCounter, decode, encode
from swarm.protocol.messages import (
    CLOCKS,
    RADIOS,
    EpisodeEnd,
    RobotObservation,
    RoundDone,
    RoundGo,
    VelocityCommand,
    WorldInfo,
    WorldState,
    as_ints,
    as_points,
    as_poses,
)
from swarm.protocol.views import keep_defenders, to_wire
from swarm.schedule import is_trigger
from swarm.tasks.build import problem_from_view
from swarm.transport.zenoh import client_session, publisher, serve, sync, watch_liveliness
from swarm.world.knowledge import Knowledge
from swarm.world.sim import World

log = logging.getLogger("world_server")
TEAMS = ("swat", "scout")


@dataclass
class ServerStats:
    """What the clock saw: late answers by robot, agents lost, wall time per phase."""

    late: dict[int, int] = field(default_factory=dict)  # robot -> deadlines missed
    lost: list[int] = field(default_factory=list)  # robots whose token went, in order
    joined_s: float = 0.0  # start until every expected agent was live
    live_at_start: int = 0
    steps_per_s: float = 0.0
    control_drops: dict[str, int] = field(default_factory=dict)


class WorldServer:
    """One episode of `cfg` with `seed`, served to the agents of run `run`."""

    def __init__(self, cfg: ScenarioCfg, seed: int, *, run: str, connect: list[str],
                 steps: int | None = None, clock: str = "lockstep", radio: str = "sim",
                 algo: str = "ks2", k: int | None = None, deadline: float = 10.0,
                 join_timeout: float = 60.0, viewers: int = 0) -> None:
        if clock not in CLOCKS:
            raise SwarmError(f"--clock must be one of {', '.join(CLOCKS)}, got {clock!r}")
        if radio not in RADIOS:
            raise SwarmError(f"--radio must be one of {', '.join(RADIOS)}, got {radio!r}")
        if algo not in KS_FAMILY:
            raise SwarmError(f"agents run the KS family ({', '.join(KS_FAMILY)}); "
                             f"--algo {algo!r} runs in-process only (`swarm sim`)")
        self.cfg, self.seed, self.run = cfg, seed, keys.check_name(run, "run id")
        self.steps = cfg.world.steps if steps is None else steps
        self.clock, self.radio, self.algo, self.k = clock, radio, algo, k
        self.deadline, self.join_timeout = deadline, join_timeout
        self.viewers = viewers  # viewer bridges to wait for before the first step
        self.viewers_live: set[int] = set()
        self.world = World(cfg, seed)
        self.knowledge = Knowledge(cfg)
        d = self.world.n_defenders
        self.ids = np.arange(d, dtype=np.int64)
        self.team_of = {int(i): ("swat" if i < self.world.n_swat else "scout")
                        for i in self.ids}
        self.result = EpisodeResult(seed=seed, algo=algo, steps=self.steps)
        self.stats = ServerStats()
        self.drops = DropCounter()
        self.live: set[int] = set()
        self.assignments: list[list[int]] = []  # per step: task id of each defender (-1)
        self._q: queue.Queue[tuple[str, Any]] = queue.Queue()
        self.session = client_session(connect)
        self._open()

    # ------------------------------------------------------------------ zenoh
    def info(self) -> WorldInfo:
        w = self.world
        ids = self.ids.tolist()
        return WorldInfo(self.run, self.cfg.name, self.seed, self.clock, self.radio,
                         self.cfg.world.size, self.cfg.world.dt, self.steps,
                         self.cfg.swat.comm_range, tuple(ids[:w.n_swat]),
                         tuple(ids[w.n_swat:]), as_ints(w.target_ids), self.algo,
                         self.k or 0, scenario_to_json(self.cfg))

    def _open(self) -> None:
        s, run = self.session, self.run
        self._info = serve(s, keys.world_info(run), encode(self.info()))
        self._pub_view = {t: publisher(s, keys.team_view(run, t)) for t in TEAMS}
        self._pub_go = {t: publisher(s, keys.round_go(run, t)) for t in TEAMS}
        self._pub_state = publisher(s, keys.world_state(run))
        self._pub_end = publisher(s, keys.episode_end(run))
        self._obs = {int(i): publisher(s, keys.observation(run, self.team_of[int(i)], int(i)),
                                       reliable=False) for i in self.ids}
        self._subs = [
            s.declare_subscriber(keys.commands(run), lambda x: self._q.put(("msg", x.payload.to_bytes()))),
            s.declare_subscriber(keys.rounds_done(run), lambda x: self._q.put(("msg", x.payload.to_bytes()))),
            watch_liveliness(s, keys.alive_all(run), lambda k, a: self._q.put(("alive", (k, a)))),
        ]
        sync(s)

    def close(self) -> None:
        if self.session.is_closed():
            return
        try:
            self._pub_end.put(encode(EpisodeEnd(self.world.step_count, "closed")))
        finally:
            self.session.close()

    # ------------------------------------------------------------------ inbox
    def _pump(self, timeout: float) -> Any:
        """The next decoded message (liveliness changes applied), None on timeout."""
        try:
            kind, data = self._q.get(timeout=max(timeout, 0.0))
        except queue.Empty:
            return None
        if kind == "alive":
            self._alive(*data)
            return "alive"
        msg = decode(data, self.drops)
        return msg if msg is not None else "drop"

    def _alive(self, key: str, alive: bool) -> None:
        who = keys.alive_robot(key)
        if who is not None and who[0] == keys.VIEWER:
            (self.viewers_live.add if alive else self.viewers_live.discard)(who[1])
            return
        if who is None or who[1] not in self.team_of or self.team_of[who[1]] != who[0]:
            self.drops.add("foreign_token")
            return
        robot = who[1]
        if alive and robot not in self.live:
            self.live.add(robot)
            if self.world.step_count:
                log.info("robot %d joined at step %d", robot, self.world.step_count)
        elif not alive and robot in self.live:
            self.live.discard(robot)
            self.stats.lost.append(robot)
            log.warning("robot %d lost (its liveliness token went) at step %d; the team "
                        "carries on without it", robot, self.world.step_count)

    def _wait(self, want: set[int], accept: Any, what: str) -> dict[int, Any]:
        """Answers from the robots in `want` that `accept(msg)` takes (robot -> msg), until
        all still-live ones answered or the deadline passed (then the late are logged)."""
        got: dict[int, Any] = {}
        end = time.monotonic() + self.deadline
        while True:
            missing = (want & self.live) - set(got)
            if not missing:
                return got
            left = end - time.monotonic()
            if left <= 0:
                for r in sorted(missing):
                    self.stats.late[r] = self.stats.late.get(r, 0) + 1
                log.warning("step %d: no %s from robots %s within %.1f s; going on without",
                            self.world.step_count, what, sorted(missing), self.deadline)
                return got
            msg = self._pump(left)
            robot = accept(msg)
            if robot is not None and robot in want:
                got[robot] = msg

    def join(self) -> None:
        """Wait until every defender's agent is live (or the join timeout)."""
        t0 = time.monotonic()
        want = set(self.team_of)
        while (want - self.live or len(self.viewers_live) < self.viewers) \
                and time.monotonic() - t0 < self.join_timeout:
            self._pump(0.2)
        if len(self.viewers_live) < self.viewers:
            log.warning("no viewer bridge after %.0f s; starting without", self.join_timeout)
        self.stats.joined_s = time.monotonic() - t0
        self.stats.live_at_start = len(self.live)
        if want - self.live:
            log.warning("%d of %d agents live after %.0f s (missing %s); starting without "
                        "them", len(self.live), len(want), self.join_timeout,
                        _ids(sorted(want - self.live)))
        else:
            log.info("all %d agents live after %.2f s", len(want), self.stats.joined_s)

    # ------------------------------------------------------------------ the episode
    def run_episode(self, on_step: Any = None) -> EpisodeResult:
        self.join()
        res, cfg, w = self.result, self.cfg, self.world
        tasks_by_id: dict[int, int] = {}
        captured = False
        start = time.perf_counter()
        for step in range(self.steps):
            tick = time.monotonic()
            live = np.isin(self.ids, sorted(self.live))
            obs = w.observe()
            self.knowledge.update(obs if live.all() else obs.subset(live))
            view = keep_defenders(self.knowledge.view(), live) if not live.all() \
                else self.knowledge.view()
            problem = problem_from_view(view, cfg, previous=tasks_by_id)
            trigger = res.triggers if is_trigger(step, cfg, captured) else -1
            prev = np.array([tasks_by_id.get(int(i), IDLE) for i in view.ids], dtype=np.int64)
            wire = encode(to_wire(view, prev, trigger))
            for t in TEAMS:
                self._pub_view[t].put(wire)
            self._observations(obs, live)
            assign = problem.initial
            if trigger >= 0 and self.clock == "lockstep":
                assign = self._coordinate(step, trigger, problem)
            if trigger >= 0:
                res.triggers += 1
            cmds = self._commands(step, {int(i) for i in view.ids}, tick)
            if self.clock == "realtime":
                assign = _reported(problem, cmds, assign)
            tasks_by_id = problem.assignment_to_ids(assign)
            self.assignments.append([tasks_by_id.get(int(i), IDLE) for i in self.ids])
            res.utility += TeamUtility(problem).rho(assign)
            cmd = np.zeros((len(self.ids), 2))
            for r, c in cmds.items():
                cmd[r] = (c.v, c.omega)
            events = w.step(cmd)
            captured = events.captures > 0
            res.score_trace.append(w.score().score)
            self._state(step, tasks_by_id)
            if on_step is not None:
                on_step(step)
        sc = w.score()
        res.captures, res.taken, res.preserved, res.score = (sc.captures, sc.taken,
                                                             sc.preserved, sc.score)
        res.wall_s = time.perf_counter() - start
        self.stats.steps_per_s = self.steps / res.wall_s if res.wall_s > 0 else 0.0
        self.stats.control_drops = self.drops.as_dict()
        self._pub_end.put(encode(EpisodeEnd(self.steps, "finished")))
        return res

    def _observations(self, obs: Any, live: np.ndarray) -> None:
        for d in np.flatnonzero(live).tolist():
            det = obs.detections(d)
            self._obs[d].put(encode(RobotObservation(
                obs.step, obs.time, d, as_poses(obs.pose[d:d + 1])[0], as_ints(det.target_ids),
                as_points(det.target_pos), as_ints(det.resource_ids),
                as_points(det.resource_pos))))

    def _coordinate(self, step: int, trigger: int, problem: CoalitionProblem) -> np.ndarray:
        """The lockstep rounds of one trigger; the executed assignment (problem indices)."""
        t0 = time.perf_counter()
        res = self.result
        index = {r.id: i for i, r in enumerate(problem.robots)}
        members = set(index)
        task_index = {t.id: j for j, t in enumerate(problem.tasks)}
        own = {r.id: int(problem.initial[i]) for i, r in enumerate(problem.robots)}

        def done(rnd: int) -> Any:
            return lambda m: m.robot if isinstance(m, RoundDone) and m.step == step \
                and m.trigger == trigger and m.round == rnd else None

        self._go(RoundGo(step, trigger, 0, False, (), ()))
        self._wait(members, done(0), "radio ready")
        rounds, converged = 0, False
        senders: tuple[int, ...] = ()
        for rnd in range(1, self.cfg.coordination.rounds + 1):
            self._go(RoundGo(step, trigger, rnd, False, (), senders))
            got = self._wait(members, done(rnd), f"round {rnd}")
            rounds = rnd
            senders = tuple(sorted(r for r, m in got.items() if m.sent))
            sent = 0
            for robot, m in got.items():
                res.messages += m.messages
                res.packets += m.packets
                sent += m.packets
                j = task_index.get(m.task, IDLE)
                # a task outside the robot's capable set is not a task it can execute
                own[robot] = j if problem.capable[index[robot], j] else IDLE
            keys_ = {index[r]: m.key for r, m in got.items()}
            converged = (len(got) == len(members & self.live) and sent == 0
                         and all(m.idle for m in got.values()) and agree(problem, keys_))
            if converged:
                break
        assign = np.array([own[r.id] for r in problem.robots], dtype=np.int64)
        self._go(RoundGo(step, trigger, rounds, True,
                         tuple(IDLE if a == IDLE else problem.tasks[a].id
                               for a in assign.tolist()), ()))
        res.rounds += rounds
        res.converged += int(converged)
        wall = time.perf_counter() - t0
        res.coord_wall_s += wall
        return assign

    def _go(self, go: RoundGo) -> None:
        data = encode(go)
        for t in TEAMS:
            self._pub_go[t].put(data)

    def _commands(self, step: int, members: set[int], tick: float) -> dict[int, VelocityCommand]:
        def cmd(m: Any) -> int | None:
            return m.robot if isinstance(m, VelocityCommand) and m.step == step else None

        if self.clock == "lockstep":
            return self._wait(members, cmd, "command")
        got: dict[int, VelocityCommand] = {}
        end = tick + self.cfg.world.dt
        while (left := end - time.monotonic()) > 0:
            m = self._pump(left)
            r = cmd(m)
            if r is not None and r in members:
                got[r] = m
        return got

    def _state(self, step: int, tasks_by_id: dict[int, int]) -> None:
        w, sc = self.world, self.world.score()
        d = w.n_defenders
        ids = self.ids.tolist()
        defenders = sorted(tasks_by_id)
        self._pub_state.put(encode(WorldState(
            step, w.time, sc.captures, sc.taken, sc.preserved, sc.score,
            tuple(ids[:w.n_swat]), as_poses(w.pose[:w.n_swat]), tuple(ids[w.n_swat:d]),
            as_poses(w.pose[w.n_swat:d]), as_ints(w.target_ids), as_poses(w.pose[d:]),
            as_ints(w.pool.ids), as_points(w.pool.pos), float(self.result.utility),
            tuple(defenders), tuple(int(tasks_by_id[r]) for r in defenders))))

    def summary(self) -> dict[str, Any]:
        return {"episode": self.result.as_dict(trace=True), "server": self.stats.__dict__,
                "assignments": self.assignments,
                "scenario": self.cfg.name, "swat": self.cfg.swat.count,
                "scout": self.cfg.scout.count, "target": self.cfg.target.count,
                "algo": self.algo, "clock": self.clock, "steps": self.steps}


def _reported(problem: CoalitionProblem, cmds: dict[int, VelocityCommand],
              fallback: np.ndarray) -> np.ndarray:
    """The assignment the agents say they execute (realtime: there is no round record)."""
    by_id = {t.id: j for j, t in enumerate(problem.tasks)}
    out = fallback.copy()
    for i, r in enumerate(problem.robots):
        c = cmds.get(r.id)
        if c is not None:
            j = by_id.get(c.task, IDLE)
            out[i] = j if problem.capable[i, j] else IDLE
    return out


def _ids(ids: list[int]) -> str:
    return ", ".join(map(str, ids[:10])) + (" ..." if len(ids) > 10 else "")


def write_summary(server: WorldServer, path: str) -> None:
    with open(path + ".tmp", "w") as f:
        json.dump(server.summary(), f)
    os.replace(path + ".tmp", path)
