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

import json
import logging
import os
import queue
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from swarm.coalition.algorithms import names as algorithm_names
from swarm.config import ScenarioCfg, load_inventory, load_scenario, scenario_to_json
from swarm.episode import Episode, EpisodeResult
from swarm.errors import SwarmError
from swarm.model.problem import IDLE, CoalitionProblem, problem_to_json
from swarm.protocol import keys, ros2
from swarm.protocol.bag import McapRecorder, Trajectory
from swarm.protocol.codec import DropCounter, decode, encode
from swarm.protocol.messages import (
    CLOCKS,
    DEFENDER_TEAMS,
    PLANTS,
    RADIOS,
    TARGET_TEAM,
    EpisodeEnd,
    RoundGo,
    TargetCommand,
    TargetSense,
    VelocityCommand,
    WorldInfo,
    WorldState,
    as_ints,
    as_points,
    as_poses,
)
from swarm.protocol.views import published
from swarm.transport.zenoh import client_session, publisher, serve, sync, watch_liveliness
from swarm.world import targets as tg
from swarm.world.sim import target_ranges
from swarm.world.view import DefenderView
from world_server.clocks import LockstepClock, RealtimeClock
from world_server.options import TARGET_MODES, ServerOptions
from world_server.plant import Ros2Plant

log = logging.getLogger("world_server")


@dataclass
class ServerStats:
    """What the clock saw: late answers by robot, agents lost, wall time per phase."""

    late: dict[int, int] = field(default_factory=dict)  # robot -> deadlines missed
    lost: list[int] = field(default_factory=list)  # robots whose token went, in order
    # robots whose token came back after they were lost, in order
    rejoined: list[int] = field(default_factory=list)
    # {"time": unix s, "step", "event": "lost" | "rejoined", "robot"}: when, for fault figures
    events: list[dict[str, Any]] = field(default_factory=list)
    joined_s: float = 0.0  # start until every expected agent was live
    live_at_start: int = 0
    steps_per_s: float = 0.0
    control_drops: dict[str, int] = field(default_factory=dict)


class WorldServer:
    """One episode of `cfg` with `seed`, served to the agents of run `run`."""

    def __init__(self, cfg: ScenarioCfg, seed: int, *, run: str, connect: list[str],
                 steps: int | None = None, clock: str = "lockstep", radio: str = "sim",
                 algo: str = "ks2", k: int | None = None, deadline: float = 10.0,
                 join_timeout: float = 60.0, viewers: int = 0, targets: str = "world",
                 pace: float = 0.0, plant: str = "sim", inventory: dict[str, Any] | None = None,
                 trajectory: str | None = None, mcap: str | None = None) -> None:
        if clock not in CLOCKS:
            raise SwarmError(f"--clock must be one of {', '.join(CLOCKS)}, got {clock!r}")
        if radio not in RADIOS:
            raise SwarmError(f"--radio must be one of {', '.join(RADIOS)}, got {radio!r}")
        if targets not in TARGET_MODES:
            raise SwarmError(f"--targets must be one of {', '.join(TARGET_MODES)}, got "
                             f"{targets!r}")
        if plant not in PLANTS:
            raise SwarmError(f"--plant must be one of {', '.join(PLANTS)}, got {plant!r}")
        if algo not in algorithm_names(agents=True):
            raise SwarmError(f"--algo {algo!r} has no agent (agents run "
                             f"{', '.join(algorithm_names(agents=True))}); `swarm sim` runs every "
                             f"algorithm in-process")
        self.cfg, self.seed, self.run = cfg, seed, keys.check_name(run, "run id")
        self.steps = cfg.world.steps if steps is None else steps
        self.clock, self.radio, self.algo, self.k = clock, radio, algo, k
        self.deadline, self.join_timeout = deadline, join_timeout
        if pace < 0:
            raise SwarmError(f"--pace must be >= 0, got {pace}")
        self.pace = pace  # lockstep: steps per wall second at most (0: no limit)
        self.viewers = viewers  # viewer bridges to wait for before the first step
        self.viewers_live: set[int] = set()
        clock_of = LockstepClock if clock == "lockstep" else RealtimeClock
        self.episode = Episode(cfg, seed, clock_of(self), algo=algo, steps=self.steps)
        self.world, self.result = self.episode.world, self.episode.result
        d = self.world.n_defenders
        self.ids = np.arange(d, dtype=np.int64)
        self.team_of = {int(i): ("swat" if i < self.world.n_swat else "scout")
                        for i in self.ids}
        # TARGET robots as processes (`targets="agents"`): robot d + k plays slot k of the
        # world's targets for the whole episode, whichever intruder that slot now holds
        self.target_robots = [d + k for k in range(self.world.n_target)] \
            if targets == "agents" else []
        self.targets_live: set[int] = set()
        self._target_cmds: dict[int, TargetCommand] = {}  # robot -> its newest answer
        self._sensed_early = -1  # realtime: the step whose senses went out with its view
        self._sensed_waypoints = np.empty((0, 2))  # the waypoints those senses carried
        # lockstep: (step, trigger, problem, executed assignment) of the last trigger whose
        # rounds converged
        self.last_converged: tuple[int, int, CoalitionProblem, np.ndarray] | None = None
        if self.target_robots:
            self.world.target_policy = self._target_policy
        self.stats = ServerStats()
        self.drops = DropCounter()
        self.live: set[int] = set()
        self.assignments: list[list[int]] = []  # per step: task id of each defender (-1)
        self._q: queue.Queue[tuple[str, Any]] = queue.Queue()
        self.session = client_session(connect)
        self._open()
        self.plant_kind = plant
        self.plant: Ros2Plant | None = None
        # every robot's ROS 2 name: the plant's topics, the recordings' topics
        teams = ros2.teams_of(self.world.n_swat, self.world.n_scout, self.world.n_target)
        names = [ros2.robot_name(teams[r], r) for r in sorted(teams)]
        if plant == "ros2":
            try:
                self.plant = Ros2Plant(self.session, ros2.ros_robots(teams, inventory),
                                       lockstep=clock == "lockstep", deadline=deadline)
            except BaseException:
                self.session.close()
                raise
            self.world.plant = self.plant
        self.trajectory_path = trajectory
        self.trajectory = Trajectory(names, d) if trajectory or mcap else None
        self.mcap: McapRecorder | None = McapRecorder(mcap, names, d) if mcap else None

    # ------------------------------------------------------------------ zenoh
    def info(self) -> WorldInfo:
        w = self.world
        ids = self.ids.tolist()
        return WorldInfo(run=self.run, scenario=self.cfg.name, seed=self.seed, clock=self.clock,
                         radio=self.radio, size=self.cfg.world.size, dt=self.cfg.world.dt,
                         steps=self.steps, radio_range=self.cfg.swat.comm_range,
                         swat_ids=tuple(ids[:w.n_swat]), scout_ids=tuple(ids[w.n_swat:]),
                         target_ids=as_ints(w.target_ids), algo=self.algo, k=self.k or 0,
                         config=scenario_to_json(self.cfg))

    def _open(self) -> None:
        s, run = self.session, self.run
        self._info = serve(s, keys.world_info(run), encode(self.info()))
        self._pub_view = {t: publisher(s, keys.team_view(run, t)) for t in DEFENDER_TEAMS}
        self._pub_go = {t: publisher(s, keys.round_go(run, t)) for t in DEFENDER_TEAMS}
        self._pub_state = publisher(s, keys.world_state(run))
        self._pub_end = publisher(s, keys.episode_end(run))
        self._pub_sense = {r: publisher(s, keys.target_sense(run, r))
                           for r in self.target_robots}
        self._subs = [
            s.declare_subscriber(keys.commands(run), lambda x: self._q.put(("msg", x.payload.to_bytes()))),
            s.declare_subscriber(keys.rounds_done(run), lambda x: self._q.put(("msg", x.payload.to_bytes()))),
            watch_liveliness(s, keys.alive_all(run), lambda k, a: self._q.put(("alive", (k, a)))),
        ]
        sync(s)

    def close(self) -> None:
        if self.mcap is not None:
            self.mcap.close()
        if self.session.is_closed():
            return
        try:
            if self.episode.step_count < self.steps:  # (a finished episode said so)
                self._pub_end.put(encode(EpisodeEnd(step=self.world.step_count, reason="closed")))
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
        if isinstance(msg, TargetCommand):  # kept, whoever was waiting for something else
            self._target_cmds[msg.robot] = msg
        return msg if msg is not None else "drop"

    def _alive(self, key: str, alive: bool) -> None:
        who = keys.alive_robot(key)
        if who is not None and who[0] == keys.VIEWER:
            (self.viewers_live.add if alive else self.viewers_live.discard)(who[1])
            return
        if who is not None and who[0] == TARGET_TEAM and who[1] in self.target_robots:
            robot = who[1]
            if alive and robot not in self.targets_live:
                self.targets_live.add(robot)
                if robot in self.stats.lost:
                    self._event("rejoined", robot)
                    log.info("TARGET robot %d rejoined at step %d", robot, self.world.step_count)
            elif not alive and robot in self.targets_live:
                self.targets_live.discard(robot)
                self._event("lost", robot)
                log.warning("TARGET robot %d lost (its liveliness token went) at step %d; "
                            "it stops where it is", robot, self.world.step_count)
            return
        if who is None or who[1] not in self.team_of or self.team_of[who[1]] != who[0]:
            self.drops.add("foreign_token")
            return
        robot = who[1]
        if alive and robot not in self.live:
            self.live.add(robot)
            if robot in self.stats.lost:
                self._event("rejoined", robot)
            if self.world.step_count:
                log.info("robot %d joined at step %d", robot, self.world.step_count)
        elif not alive and robot in self.live:
            self.live.discard(robot)
            self._event("lost", robot)
            log.warning("robot %d lost (its liveliness token went) at step %d; the team "
                        "carries on without it", robot, self.world.step_count)

    def _event(self, event: str, robot: int) -> None:
        (self.stats.lost if event == "lost" else self.stats.rejoined).append(robot)
        self.stats.events.append({"time": time.time(), "step": self.world.step_count,
                                  "event": event, "robot": robot})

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
                    for r in late:
                        self.stats.late[r] = self.stats.late.get(r, 0) + 1
                    log.warning("step %d: no %s from robots %s within %.1f s; going on "
                                "without", self.world.step_count, what, late, self.deadline)
                return got
            take(self._pump(left))

    def join(self) -> None:
        """Wait until every defender's agent is live (or the join timeout)."""
        t0 = time.monotonic()
        want = set(self.team_of)
        targets = set(self.target_robots)
        while (want - self.live or targets - self.targets_live
               or len(self.viewers_live) < self.viewers) \
                and time.monotonic() - t0 < self.join_timeout:
            self._pump(0.2)
        if targets - self.targets_live:
            log.warning("%d of %d TARGET agents live after %.0f s (missing %s); the missing "
                        "stay where they are", len(self.targets_live), len(targets),
                        self.join_timeout, _ids(sorted(targets - self.targets_live)))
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
    def run_episode(self, on_step: Callable[[int], None] | None = None) -> EpisodeResult:
        """Wait for the agents, then run the episode's steps (`swarm.episode.Episode`) with
        this server's clock as the coordinator; the agents are told it ended."""
        self.join()
        if self.plant is not None:
            self.plant.start(self.world, self.join_timeout)
        start_ns = time.time_ns()
        for rec in (self.trajectory, self.mcap):
            if rec is not None:
                rec.start_ns = start_ns
        self.episode.on_step = on_step
        res = self.episode.run()
        self.stats.steps_per_s = self.steps / res.wall_s if res.wall_s > 0 else 0.0
        self.stats.control_drops = self.drops.as_dict()
        self._pub_end.put(encode(EpisodeEnd(step=self.steps, reason="finished")))
        return res

    def publish_view(self, view: DefenderView, trigger: int, previous: dict[int, int]) -> None:
        wire = encode(published(view, previous, trigger))
        for t in DEFENDER_TEAMS:
            self._pub_view[t].put(wire)

    def commands_lockstep(self, step: int, members: set[int]) -> dict[int, VelocityCommand]:
        """Every live member's command of `step` (or those in by the deadline)."""
        return self.wait_for(members, lambda m: _command_of(m, step), "command")

    def commands_until(self, step: int, members: set[int],
                       end: float) -> dict[int, VelocityCommand]:
        """The members' commands of `step` that arrive before monotonic time `end`."""
        got: dict[int, VelocityCommand] = {}
        while (left := end - time.monotonic()) > 0:
            m = self._pump(left)
            r = _command_of(m, step)
            if r is not None and r in members:
                got[r] = m
        return got

    def publish_senses(self, swats: tg.Swats) -> None:
        """Send each live TARGET robot what it senses now (SWATs as `swats` give them)."""
        w, d = self.world, self.world.n_defenders
        step = w.step_count
        pose = w.pose[d:]
        sensing, threat, close = target_ranges(self.cfg)
        shares = tg.senses(pose[:, :2], swats, w.pool.pos, sensing, threat, close)
        for k, (ri, si) in enumerate(shares):
            robot = self.target_robots[k]
            if robot in self.targets_live:
                self._pub_sense[robot].put(encode(TargetSense(
                    step=step, robot=robot, intruder=int(w.target_ids[k]),
                    pose=as_poses(pose[k:k + 1])[0], waypoint=as_points(w.waypoints[k:k + 1])[0],
                    resources=as_points(w.pool.pos[ri]),
                    swat_pose=as_poses(np.column_stack([swats.xy[si], swats.heading[si]])),
                    swat_speed=tuple(float(v) for v in swats.speed[si]))))
        self._sensed_waypoints = w.waypoints.copy()

    def senses_early(self) -> None:
        """Realtime: the TARGETs' senses go out with the step's view (SWAT speeds of the
        last commands), so that they answer within the step's period, beside the
        defenders, instead of after it."""
        if self.target_robots:
            w = self.world
            s = w.n_swat
            self.publish_senses(tg.Swats(w.pose[:s, :2], w.pose[:s, 2], w.last_cmd[:s, 0]))
            self._sensed_early = w.step_count

    def _target_policy(self, swats: tg.Swats) -> tuple[np.ndarray, np.ndarray]:
        """The TARGET robots' decisions of this step (`World.target_policy`): each live one
        is sent what it senses and answers its steering point and waypoint; one that is
        gone or late holds where it is (its waypoint kept). Lockstep waits for every live
        one; realtime sent the senses with the view (`senses_early`) and takes the answers
        that came within the step."""
        w, d = self.world, self.world.n_defenders
        step, size = w.step_count, self.cfg.world.size
        pose = w.pose[d:]
        early = self._sensed_early == step  # realtime sent them with the view
        if early:
            while self._pump(0.0) is not None:  # what is already here
                pass
            got = {r: m for r, m in self._target_cmds.items() if m.step == step}
            late = [r for r in self.targets_live if r not in got]
            for r in late:
                self.stats.late[r] = self.stats.late.get(r, 0) + 1
        else:
            self.publish_senses(swats)
            got = self.wait_for(set(self.target_robots),
                                lambda m: _target_command_of(m, step), "TARGET command",
                                self.targets_live)
        return target_decisions(pose[:, :2], w.waypoints,
                                self._sensed_waypoints if early else None,
                                self.target_robots, got, size)

    def go(self, go: RoundGo) -> None:
        data = encode(go)
        for t in DEFENDER_TEAMS:
            self._pub_go[t].put(data)

    def publish_state(self, step: int, tasks_by_id: dict[int, int]) -> None:
        w, sc = self.world, self.world.score()
        d = w.n_defenders
        ids = self.ids.tolist()
        self.assignments.append([tasks_by_id.get(int(i), IDLE) for i in self.ids])
        if self.trajectory is not None or self.mcap is not None:
            score = (sc.captures, sc.taken, sc.score)
            u = float(self.result.utility)
            args = (w.time, w.pose, w.last_cmd, np.array(self.assignments[-1]))
            if self.trajectory is not None:
                self.trajectory.add(step, *args, *score, u)
            if self.mcap is not None:
                self.mcap.step(*args, score, u)
        defenders = sorted(tasks_by_id)
        state = WorldState(
            step=step, time=w.time, captures=sc.captures, taken=sc.taken, preserved=sc.preserved,
            score=sc.score, swat_ids=tuple(ids[:w.n_swat]), swat_pose=as_poses(w.pose[:w.n_swat]),
            scout_ids=tuple(ids[w.n_swat:d]), scout_pose=as_poses(w.pose[w.n_swat:d]),
            target_ids=as_ints(w.target_ids), target_pose=as_poses(w.pose[d:]),
            resource_ids=as_ints(w.pool.ids), resource_pos=as_points(w.pool.pos),
            utility=float(self.result.utility), defender_ids=tuple(defenders),
            defender_task=tuple(int(tasks_by_id[r]) for r in defenders))
        self._pub_state.put(encode(state))

    def summary(self) -> dict[str, Any]:
        last = None
        if self.last_converged is not None:
            step, trigger, problem, assign = self.last_converged
            last = {"step": step, "trigger": trigger, "problem": problem_to_json(problem),
                    "assignment": [int(a) for a in assign]}
        return {"episode": self.result.as_dict(trace=True), "server": self.stats.__dict__,
                "assignments": self.assignments, "last_converged": last,
                "scenario": self.cfg.name, "swat": self.cfg.swat.count,
                "scout": self.cfg.scout.count, "target": self.cfg.target.count,
                "target_agents": len(self.target_robots), "plant": self.plant_kind,
                "plant_drops": self.plant.drops if self.plant else {},
                "plant_late": self.plant.late if self.plant else {},
                "algo": self.algo, "clock": self.clock, "steps": self.steps}


def start(opts: ServerOptions) -> WorldServer:
    """The server `opts` describe: its scenario and inventory loaded (SwarmError if not)."""
    cfg = load_scenario(opts.scenario)
    if opts.robots is not None:
        cfg = cfg.scaled(opts.robots, opts.density)
    inventory = load_inventory(opts.inventory) if opts.inventory else None
    return WorldServer(cfg, opts.seed, run=opts.run, connect=[opts.connect], steps=opts.steps,
                       clock=opts.clock, radio=opts.radio, algo=opts.algo, k=opts.k,
                       deadline=opts.deadline, join_timeout=opts.join_timeout,
                       viewers=opts.viewers, targets=opts.targets, pace=opts.pace,
                       plant=opts.plant, inventory=inventory, trajectory=opts.trajectory,
                       mcap=opts.mcap)


def target_decisions(xy: np.ndarray, waypoints: np.ndarray, sensed: np.ndarray | None,
                     robots: list[int], got: dict[int, TargetCommand],
                     size: float) -> tuple[np.ndarray, np.ndarray]:
    """(steering goals, waypoints) of the TARGETs (rows as `robots`, world ids) from their
    answers `got`: one that did not answer holds where it is (`xy`), its waypoint kept; an
    answer's waypoint is clipped to the workspace. Realtime passes the waypoints its
    senses carried (`sensed`): a waypoint the world redrew since (the target reached it)
    stands and the target heads for it, since the answer was about the old one."""
    goal, out = xy.copy(), waypoints.copy()
    redrawn = (np.zeros(len(out), dtype=bool) if sensed is None
               else (waypoints != sensed).any(axis=1))
    for k, robot in enumerate(robots):
        if redrawn[k]:
            goal[k] = waypoints[k]
        elif robot in got:
            goal[k] = got[robot].goal
            out[k] = np.clip(got[robot].waypoint, 0.0, size)
    return goal, out


def _target_command_of(m: Any, step: int) -> int | None:
    return m.robot if isinstance(m, TargetCommand) and m.step == step else None


def _command_of(m: Any, step: int) -> int | None:
    return m.robot if isinstance(m, VelocityCommand) and m.step == step else None


def _ids(ids: list[int]) -> str:
    return ", ".join(map(str, ids[:10])) + (" ..." if len(ids) > 10 else "")


def write_summary(server: WorldServer, path: str) -> None:
    """The summary (JSON) at `path`, and the trajectory beside it when one was asked."""
    if server.trajectory is not None and server.trajectory_path:
        server.trajectory.save(server.trajectory_path)
    with open(path + ".tmp", "w") as f:
        json.dump(server.summary(), f)
    os.replace(path + ".tmp", path)
