"""The world server: owns the simulated world, the team's shared knowledge and the clock.

Each step it
1. senses for the live defenders (`World.observe`, restricted to robots whose agent holds
   a liveliness token) and updates the team's knowledge (`Knowledge`: coverage,
   detections, the online GMM; the simulation's stand-in for a shared map, so the heavy
   estimator runs in one process, docs/runtime.md);
2. publishes that knowledge as a `TeamView` per team;
3. at a coordination trigger, with `--clock lockstep`, calls the coalition rounds
   (`RoundGo`): round 0 lets every agent take its place on the radio, rounds 1.. are
   KS-COAL rounds, and it stops as soon as the round's answers (`RoundDone`) say the
   team has converged, by the in-process driver's own test, or after
   `coordination.rounds`;
4. waits for every live agent's `VelocityCommand` (lockstep; `--clock realtime` takes
   what arrived within the step's wall-clock period), steps the world and publishes the
   `WorldState` for the viewer bridge.

The step loop is `swarm.episode.Episode`, the one `swarm sim` runs; this server is its
coordinator through one of the clocks of world_server/clocks.py, and owns the Zenoh side.

A robot whose agent disappears (its token goes) leaves the team's problem from the next
step on; its body stays where it stopped. An agent that misses a deadline is logged by id
and counted as late; the step goes on without it. So one seed with `--clock lockstep`
gives the same episode as `swarm sim` with that seed (tests/integration/test_swarm_up.py).
"""
from __future__ import annotations

import dataclasses
import logging
import queue
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from swarm.coalition.algorithms import algorithm
from swarm.coalition.algorithms import names as algorithm_names
from swarm.config import ScenarioCfg, load_inventory, load_scenario, scenario_to_json
from swarm.episode import Episode, EpisodeResult
from swarm.errors import SwarmError
from swarm.files import write_json_atomic
from swarm.model.problem import IDLE, CoalitionProblem, problem_to_json
from swarm.protocol import keys, ros2
from swarm.protocol.codec import DropCounter, decode, encode
from swarm.protocol.messages import (
    CLOCKS,
    DEFENDER_TEAMS,
    PLANTS,
    RADIOS,
    EpisodeEnd,
    RoundGo,
    TargetCommand,
    VelocityCommand,
    WorldInfo,
    WorldState,
    as_ints,
    as_points,
    as_poses,
)
from swarm.protocol.views import published
from swarm.transport.zenoh import client_session, publisher, serve, sync, watch_liveliness
from swarm.world.view import DefenderView
from world_server.clocks import LockstepClock, RealtimeClock
from world_server.liveness import Liveness, ServerStats
from world_server.options import TARGET_MODES, ServerOptions
from world_server.plant import Ros2Plant
from world_server.recorder import Recorder
from world_server.target_proxy import TargetProxy, target_decisions

log = logging.getLogger("world_server")


def check_options(opts: ServerOptions) -> None:
    """SwarmError, in one line, for options no server can run."""
    for flag, value, allowed in (("clock", opts.clock, CLOCKS), ("radio", opts.radio, RADIOS),
                                 ("targets", opts.targets, TARGET_MODES),
                                 ("plant", opts.plant, PLANTS)):
        if value not in allowed:
            raise SwarmError(f"--{flag} must be one of {', '.join(allowed)}, got {value!r}")
    if opts.algo not in algorithm_names(agents=True):
        raise SwarmError(f"--algo {opts.algo!r} has no agent (agents run "
                         f"{', '.join(algorithm_names(agents=True))}); `swarm sim` runs every "
                         f"algorithm in-process")
    algorithm(opts.algo).check_k(opts.k)
    if opts.pace < 0:
        raise SwarmError(f"--pace must be >= 0, got {opts.pace}")


def scenario_of(opts: ServerOptions) -> ScenarioCfg:
    cfg = load_scenario(opts.scenario)
    if opts.between is not None:
        cfg = dataclasses.replace(cfg, coordination=dataclasses.replace(
            cfg.coordination, between=opts.between))
    return cfg if opts.robots is None else cfg.scaled(opts.robots, opts.density)


class Wiring:
    """The server's Zenoh side: one client session, its publishers, and the subscriptions
    (commands, round answers, liveliness tokens) that feed one queue."""

    def __init__(self, opts: ServerOptions, info: WorldInfo, target_robots: list[int]) -> None:
        self.queue: queue.Queue[tuple[str, Any]] = queue.Queue()
        self.session = s = client_session([opts.connect])
        run = opts.run
        self._info = serve(s, keys.world_info(run), encode(info))
        self.view = {t: publisher(s, keys.team_view(run, t)) for t in DEFENDER_TEAMS}
        self.go = {t: publisher(s, keys.round_go(run, t)) for t in DEFENDER_TEAMS}
        self.state = publisher(s, keys.world_state(run))
        self.end = publisher(s, keys.episode_end(run))
        self.sense = {r: publisher(s, keys.target_sense(run, r)) for r in target_robots}
        put = self.queue.put
        self._subs = [
            s.declare_subscriber(keys.commands(run), lambda x: put(("msg", x.payload.to_bytes()))),
            s.declare_subscriber(keys.rounds_done(run), lambda x: put(("msg", x.payload.to_bytes()))),
            watch_liveliness(s, keys.alive_all(run), lambda k, a: put(("alive", (k, a)))),
        ]
        sync(s)

    def to_defenders(self, pubs: dict[str, Any], data: bytes) -> None:
        for t in DEFENDER_TEAMS:
            pubs[t].put(data)


class WorldServer:
    """One episode, served to the agents of run `opts.run`. `cfg` and `inventory` default to
    what `opts` names (its scenario, scaled to `opts.robots`; its inventory file)."""

    def __init__(self, opts: ServerOptions, cfg: ScenarioCfg | None = None,
                 inventory: dict[str, Any] | None = None) -> None:
        check_options(opts)
        self.opts = opts
        self.cfg = cfg = scenario_of(opts) if cfg is None else cfg
        self.run = keys.check_name(opts.run, "run id")
        self.steps = cfg.world.steps if opts.steps is None else opts.steps
        self.deadline = opts.deadline
        self.pace = opts.pace  # lockstep: steps per wall second at most (0: no limit)
        # lockstep: a quiet robot's round is not waited for (the agents skip the same answers)
        self.quiet_rounds = algorithm(opts.algo).quiet_when_idle and opts.radio == "sim"
        clock_of = LockstepClock if opts.clock == "lockstep" else RealtimeClock
        self.episode = Episode(cfg, opts.seed, clock_of(self), algo=opts.algo, steps=self.steps)
        self.world, self.result = self.episode.world, self.episode.result
        d = self.world.n_defenders
        self.ids = np.arange(d, dtype=np.int64)
        target_robots = [d + k for k in range(self.world.n_target)] \
            if opts.targets == "agents" else []
        # lockstep: (step, trigger, problem, executed assignment) of the last trigger whose
        # rounds converged
        self.last_converged: tuple[int, int, CoalitionProblem, np.ndarray] | None = None
        self.stats = ServerStats()
        self.drops = DropCounter()
        team_of = {int(i): ("swat" if i < self.world.n_swat else "scout") for i in self.ids}
        self.liveness = Liveness(team_of, target_robots, self.stats, self.drops,
                                 lambda: self.world.step_count)
        self.wiring = Wiring(opts, self.info(), target_robots)
        self._q = self.wiring.queue
        self.targets: TargetProxy | None = None
        if target_robots:
            self.targets = TargetProxy(self.world, cfg, target_robots,
                                       lambda r, data: self.wiring.sense[r].put(data),
                                       self.liveness, self.stats, self.wait_for, self._drain)
            self.world.target_policy = self.targets.policy
        self.plant: Ros2Plant | None = None
        if opts.plant == "ros2":
            teams = ros2.teams_of(self.world.n_swat, self.world.n_scout, self.world.n_target)
            if inventory is None and opts.inventory:
                inventory = load_inventory(opts.inventory)
            try:
                self.plant = Ros2Plant(self.wiring.session, ros2.ros_robots(teams, inventory),
                                       lockstep=opts.clock == "lockstep", deadline=opts.deadline)
            except BaseException:
                self.wiring.session.close()
                raise
            self.world.plant = self.plant
        self.recorder = Recorder(self.world, opts.trajectory, opts.mcap)

    @property
    def live(self) -> set[int]:
        """The defenders whose agents are live now."""
        return self.liveness.live

    # ------------------------------------------------------------------ zenoh
    def info(self) -> WorldInfo:
        w, o = self.world, self.opts
        ids = self.ids.tolist()
        return WorldInfo(run=self.run, scenario=self.cfg.name, seed=o.seed, clock=o.clock,
                         radio=o.radio, size=self.cfg.world.size, dt=self.cfg.world.dt,
                         steps=self.steps, radio_range=self.cfg.swat.comm_range,
                         swat_ids=tuple(ids[:w.n_swat]), scout_ids=tuple(ids[w.n_swat:]),
                         target_ids=as_ints(w.target_ids), algo=o.algo, k=o.k or 0,
                         config=scenario_to_json(self.cfg))

    def close(self) -> None:
        self.recorder.close()
        session = self.wiring.session
        if session.is_closed():
            return
        try:
            if self.episode.step_count < self.steps:  # (a finished episode said so)
                self.wiring.end.put(encode(EpisodeEnd(step=self.world.step_count,
                                                      reason="closed")))
        finally:
            session.close()

    # ------------------------------------------------------------------ inbox
    def _pump(self, timeout: float) -> Any:
        """The next decoded message (liveliness changes applied), None on timeout."""
        try:
            kind, data = self._q.get(timeout=max(timeout, 0.0))
        except queue.Empty:
            return None
        if kind == "alive":
            self.liveness.update(*data)
            return "alive"
        msg = decode(data, self.drops)
        if isinstance(msg, TargetCommand) and self.targets is not None:
            self.targets.take(msg)  # kept, whoever was waiting for something else
        return msg if msg is not None else "drop"

    def _drain(self) -> None:
        """Take in what is already queued."""
        while self._pump(0.0) is not None:
            pass

    def wait_for(self, want: set[int], accept: Any, what: str, live: set[int] | None = None,
                 deadline: float | None = None) -> dict[int, Any]:
        """Answers from the robots in `want` that `accept(msg)` takes (robot -> msg), until
        all still-live ones (`live`, default the defenders) answered or the deadline passed
        (then the late are logged)."""
        got: dict[int, Any] = {}
        end = time.monotonic() + (self.deadline if deadline is None else deadline)

        def take(msg: Any) -> None:
            robot = accept(msg)
            if robot is not None and robot in want:
                got[robot] = msg

        def missing() -> set[int]:
            return (want & (self.live if live is None else live)) - set(got)

        while True:
            if not missing():
                return got
            left = end - time.monotonic()
            if left <= 0:
                # a server that ran late (a loaded machine) finds answers that came in
                # time still queued: they count before anyone is called late (what is
                # queued now, not what keeps coming: a flood must not hold the step)
                for _ in range(self._q.qsize()):
                    take(self._pump(0.0))
                late = sorted(missing())
                if late:
                    self.stats.count_late(late)
                    log.warning("step %d: no %s from robots %s within %.1f s; going on "
                                "without", self.world.step_count, what, late, self.deadline)
                return got
            take(self._pump(left))

    def join(self) -> None:
        """Wait until every defender's agent is live (or the join timeout)."""
        t0 = time.monotonic()
        lv, timeout, viewers = self.liveness, self.opts.join_timeout, self.opts.viewers
        want, targets = set(lv.team_of), set(lv.targets)
        while (want - lv.live or targets - lv.targets_live or len(lv.viewers_live) < viewers) \
                and time.monotonic() - t0 < timeout:
            self._pump(0.2)
        if targets - lv.targets_live:
            log.warning("%d of %d TARGET agents live after %.0f s (missing %s); the missing "
                        "stay where they are", len(lv.targets_live), len(targets), timeout,
                        _ids(sorted(targets - lv.targets_live)))
        if len(lv.viewers_live) < viewers:
            log.warning("no viewer bridge after %.0f s; starting without", timeout)
        self.stats.joined_s = time.monotonic() - t0
        self.stats.live_at_start = len(lv.live)
        if want - lv.live:
            log.warning("%d of %d agents live after %.0f s (missing %s); starting without "
                        "them", len(lv.live), len(want), timeout, _ids(sorted(want - lv.live)))
        else:
            log.info("all %d agents live after %.2f s", len(want), self.stats.joined_s)

    # ------------------------------------------------------------------ the episode
    def run_episode(self, on_step: Callable[[int], None] | None = None) -> EpisodeResult:
        """Wait for the agents, then run the episode's steps (`swarm.episode.Episode`) with
        this server's clock as the coordinator; the agents are told it ended."""
        self.join()
        if self.plant is not None:
            self.plant.start(self.world, self.opts.join_timeout)
        self.recorder.start(time.time_ns())
        self.episode.on_step = on_step
        res = self.episode.run()
        self.stats.steps_per_s = self.steps / res.wall_s if res.wall_s > 0 else 0.0
        self.stats.control_drops = self.drops.as_dict()
        self.wiring.end.put(encode(EpisodeEnd(step=self.steps, reason="finished")))
        return res

    def publish_view(self, view: DefenderView, trigger: int, previous: dict[int, int]) -> None:
        self.wiring.to_defenders(self.wiring.view, encode(published(view, previous, trigger)))

    def commands_lockstep(self, step: int, members: set[int]) -> dict[int, VelocityCommand]:
        """Every live member's command of `step` (or those in by the deadline)."""
        return self.wait_for(members, lambda m: _command_of(m, step), "command")

    def commands_until(self, step: int, members: set[int], end: float,
                       stale: int = 0) -> dict[int, VelocityCommand]:
        """The members' newest commands of steps `step - stale` .. `step` that arrive
        before monotonic time `end` (a later step's over an earlier one's, else the later
        arrival)."""
        got: dict[int, VelocityCommand] = {}
        while (left := end - time.monotonic()) > 0:
            m = self._pump(left)
            r = _command_of(m, step, stale)
            if r is not None and r in members and (r not in got or got[r].step <= m.step):
                got[r] = m
        return got

    def senses_early(self) -> None:
        """Realtime: the TARGETs' senses go out with the step's view (`TargetProxy`)."""
        if self.targets is not None:
            self.targets.senses_early()

    def go(self, go: RoundGo) -> None:
        self.wiring.to_defenders(self.wiring.go, encode(go))

    def publish_state(self, step: int, tasks_by_id: dict[int, int]) -> None:
        w, sc = self.world, self.world.score()
        d = w.n_defenders
        ids = self.ids.tolist()
        utility = float(self.result.utility)
        self.recorder.step(step, w, [tasks_by_id.get(int(i), IDLE) for i in self.ids],
                           (sc.captures, sc.taken, sc.score), utility)
        defenders = sorted(tasks_by_id)
        state = WorldState(
            step=step, time=w.time, captures=sc.captures, taken=sc.taken, preserved=sc.preserved,
            score=sc.score, swat_ids=tuple(ids[:w.n_swat]), swat_pose=as_poses(w.pose[:w.n_swat]),
            scout_ids=tuple(ids[w.n_swat:d]), scout_pose=as_poses(w.pose[w.n_swat:d]),
            target_ids=as_ints(w.target_ids), target_pose=as_poses(w.pose[d:]),
            resource_ids=as_ints(w.pool.ids), resource_pos=as_points(w.pool.pos),
            utility=utility, defender_ids=tuple(defenders),
            defender_task=tuple(int(tasks_by_id[r]) for r in defenders))
        self.wiring.state.put(encode(state))

    def summary(self) -> dict[str, Any]:
        last = None
        if self.last_converged is not None:
            step, trigger, problem, assign = self.last_converged
            last = {"step": step, "trigger": trigger, "problem": problem_to_json(problem),
                    "assignment": [int(a) for a in assign]}
        o = self.opts
        return {"episode": self.result.as_dict(trace=True), "server": self.stats.__dict__,
                "assignments": self.recorder.assignments, "last_converged": last,
                "scenario": self.cfg.name, "swat": self.cfg.swat.count,
                "scout": self.cfg.scout.count, "target": self.cfg.target.count,
                "target_agents": len(self.liveness.targets), "plant": o.plant,
                "plant_drops": self.plant.drops if self.plant else {},
                "plant_late": self.plant.late if self.plant else {},
                "algo": o.algo, "clock": o.clock, "steps": self.steps}


def start(opts: ServerOptions) -> WorldServer:
    """The server `opts` describe: its scenario and inventory loaded (SwarmError if not)."""
    return WorldServer(opts)


def _command_of(m: Any, step: int, stale: int = 0) -> int | None:
    """The robot whose command of steps `step - stale` .. `step` `m` is, else None."""
    return m.robot if isinstance(m, VelocityCommand) and step - stale <= m.step <= step \
        else None


def _ids(ids: list[int]) -> str:
    return ", ".join(map(str, ids[:10])) + (" ..." if len(ids) > 10 else "")


def write_summary(server: WorldServer, path: str) -> None:
    """The summary (JSON) at `path`, and the trajectory beside it when one was asked."""
    server.recorder.save()
    write_json_atomic(path, server.summary())


__all__ = ["ServerStats", "WorldServer", "start", "target_decisions", "write_summary"]
