"""The pure, seeded world (paper sections II and V.A; docs/world.md).

`World(cfg, seed)` owns physics, sensing, the resource stream, TARGET behaviour and the
score. It has no clock and no I/O: `step(cmd)` advances one time step of `cfg.world.dt`
seconds and `observe()` returns what each defender senses. Every random draw comes from
one of three independent generators spawned from `SeedSequence(seed)`: placement,
resources, targets. Units: metres, seconds, radians.
"""
from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from swarm.config import ScenarioCfg
from swarm.world import targets as tg
from swarm.world.kinematics import clip_commands, unicycle_step
from swarm.world.resources import (
    ResourceMixture,
    ResourcePool,
    draw_resources,
    due_count,
    make_mixture,
)

CLOSE_MARGIN = 1.0  # a TARGET evades any SWAT within capture range + this, metres


def target_ranges(cfg: ScenarioCfg) -> tuple[float, float, float]:
    """(sensing, threat, close) of the TARGET rule (`targets.target_goals`), metres: it
    sees resources within its sensing, evades chasing SWATs within the threat radius (at
    most its sensing) and any SWAT within capture range + CLOSE_MARGIN."""
    sensing = cfg.target.sensing
    return sensing, min(cfg.ranges.threat, sensing), cfg.ranges.capture + CLOSE_MARGIN
ENTRY_CANDIDATES = 8  # a respawned TARGET enters at the best of this many boundary points

SWAT, SCOUT, TARGET = 0, 1, 2  # team codes
_NONE = np.empty(0, dtype=np.int64)


@dataclass(frozen=True, eq=False)
class StepEvents:
    """What happened during one step (aggregated over its physics sub-steps)."""

    captured_ids: np.ndarray  # (c,) int64 target ids captured (old ids)
    captor_ids: np.ndarray  # (c,) int64 world ids of the capturing SWATs (nearest one)
    spawned_ids: np.ndarray  # (c,) int64 target ids that entered in their place
    taken: int  # resources taken by targets
    new_resources: int  # resources generated

    @property
    def captures(self) -> int:
        return len(self.captured_ids)


@dataclass(frozen=True)
class Score:
    """The paper's objective (section II.C): captures minus resources taken."""

    captures: int
    taken: int
    preserved: int  # resources still available
    score: int  # captures - taken


@dataclass(frozen=True, eq=False)
class Observation:
    """What the defenders sense at one instant, as flat pair arrays (vectorised).

    The defender roster (ids, is_scout, pose, speed, sensing) always lists every defender in
    world-id order; `sensors` marks whose sensing the detections (and coverage) carry.
    Detection row p says defender `target_by[p]` (an index into the roster) senses target
    `target_ids[p]` at `target_pos[p]`; likewise for resources. Sorted by (defender, object).
    """

    step: int
    time: float  # seconds
    ids: np.ndarray  # (D,) int64 world ids
    is_scout: np.ndarray  # (D,) bool
    pose: np.ndarray  # (D, 3)
    speed: np.ndarray  # (D,) reference speed, m/s
    sensing: np.ndarray  # (D,) sensing radius, metres
    sensors: np.ndarray  # (D,) bool
    target_by: np.ndarray  # (P,) int64
    target_ids: np.ndarray  # (P,) int64
    target_pos: np.ndarray  # (P, 2)
    resource_by: np.ndarray  # (Q,) int64
    resource_ids: np.ndarray  # (Q,) int64
    resource_pos: np.ndarray  # (Q, 2)

    def subset(self, sensors: np.ndarray) -> Observation:
        """The same instant with only the detections of the defenders in `sensors` (a (D,)
        bool mask or roster indices), e.g. one SWAT plus every SCOUT."""
        mask = np.zeros(len(self.ids), dtype=bool)
        mask[sensors] = True
        mask &= self.sensors
        t, r = mask[self.target_by], mask[self.resource_by]
        return Observation(self.step, self.time, self.ids, self.is_scout, self.pose, self.speed,
                           self.sensing, mask, self.target_by[t], self.target_ids[t],
                           self.target_pos[t], self.resource_by[r], self.resource_ids[r],
                           self.resource_pos[r])


class Plant(Protocol):
    """What moves the robots' bodies (docs/world.md, "Plants")."""

    def move(self, pose: np.ndarray, cmd: np.ndarray, h: float) -> np.ndarray:
        """The (N, 3) poses of every robot h seconds on, under (N, 2) commands (v, omega)
        held over the h seconds, from the poses `pose`."""
        ...

    def place(self, robots: np.ndarray, poses: np.ndarray) -> None:
        """Robots (world ids) are put at poses (a captured TARGET re-entering)."""
        ...


class SimPlant:
    """The simulated plant: exact unicycles in the [0, size]^2 workspace."""

    def __init__(self, size: float) -> None:
        self.size = size

    def move(self, pose: np.ndarray, cmd: np.ndarray, h: float) -> np.ndarray:
        return unicycle_step(pose, cmd, h, self.size)

    def place(self, robots: np.ndarray, poses: np.ndarray) -> None:
        pass  # the world's pose array is the bodies


def _team_array(cfg: ScenarioCfg, attr: str) -> np.ndarray:
    teams = (cfg.swat, cfg.scout, cfg.target)
    return np.concatenate([np.full(t.count, float(getattr(t, attr))) for t in teams])


class World:
    """The simulated world. Robot world ids: SWAT 0..S-1, then SCOUT, then TARGET.

    Public state (read it, do not write it outside tests): `pose` (N, 3), `team` (N,),
    `speed` (N,), `turn_rate` (N,), `sensing` (N,), `target_ids` (T,), `waypoints` (T, 2),
    `pool` (available resources), `mixture` (the true GMM), `captures`, `taken`, `step_count`.
    """

    def __init__(self, cfg: ScenarioCfg, seed: int) -> None:
        self.cfg = cfg
        self.seed = seed
        place, res, tgt = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3))
        self._rng_res, self._rng_tgt = res, tgt
        self.n_swat, self.n_scout, self.n_target = cfg.swat.count, cfg.scout.count, cfg.target.count
        self.n_defenders = self.n_swat + self.n_scout
        n = self.n_defenders + self.n_target
        self.team = np.repeat(np.array([SWAT, SCOUT, TARGET], dtype=np.int8),
                              [self.n_swat, self.n_scout, self.n_target])
        self.speed, self.turn_rate = _team_array(cfg, "speed"), _team_array(cfg, "turn_rate")
        self.sensing = _team_array(cfg, "sensing")
        self.pose, self.waypoints = self._initial_poses(place)
        # initial target ids equal their world ids, so a target id never names a defender
        self.target_ids = np.arange(self.n_defenders, n, dtype=np.int64)
        self.next_target_id = n
        self.mixture: ResourceMixture = make_mixture(cfg.resources, cfg.world.size, res)
        self.pool = ResourcePool()
        self.captures = self.taken = self.step_count = 0
        # who decides the targets' steering points and waypoints from the SWATs this step
        # (None: the team's rule here, `targets.target_goals`; the world server sets one)
        self.target_policy: Callable[[tg.Swats], tuple[np.ndarray, np.ndarray]] | None = None
        # what moves the bodies: this simulation's unicycles, or real robots (the world
        # server's ROS 2 plant, which reads their poses back)
        self.plant: Plant = SimPlant(cfg.world.size)
        self.last_cmd = np.zeros((n, 2))  # (N, 2) the last step's commands, for recordings

    def _initial_poses(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Defenders uniform in the workspace with uniform headings; targets entering at
        uniform boundary points. Returns (poses (N, 3), target waypoints (T, 2))."""
        d, size = self.n_defenders, self.cfg.world.size
        pose = np.empty((d + self.n_target, 3))
        pose[:d, :2] = rng.uniform(0.0, size, size=(d, 2))
        pose[:d, 2] = rng.uniform(-np.pi, np.pi, size=d)
        pose[d:], waypoints = tg.boundary_poses(self.n_target, size, rng)
        return pose, waypoints

    # ---- read-only views -------------------------------------------------------------
    @property
    def time(self) -> float:
        """Simulated seconds since the start (step_count * dt, so it never drifts)."""
        return self.step_count * self.cfg.world.dt

    @property
    def n_robots(self) -> int:
        return len(self.pose)

    def score(self) -> Score:
        return Score(self.captures, self.taken, len(self.pool), self.captures - self.taken)

    def state_digest(self) -> str:
        """sha256 over the whole state (poses, ids, waypoints, resources, counters)."""
        h = hashlib.sha256()
        for a in (self.pose, self.target_ids, self.waypoints, self.pool.ids, self.pool.pos,
                  np.array([self.captures, self.taken, self.step_count, self.pool.generated,
                            self.next_target_id])):
            h.update(np.ascontiguousarray(a).tobytes())
        return h.hexdigest()

    # ---- dynamics --------------------------------------------------------------------
    def step(self, cmd: np.ndarray) -> StepEvents:
        """Advance one step of dt seconds under defender commands `cmd` (D, 2) = (v, omega),
        clipped to each robot's speed and turn rate and held over the step.

        Targets choose their steering points once per step, as the defenders do, and steer
        towards them (goto) at every physics sub-step of dt / physics_hz seconds; captures
        and takes are checked at every sub-step, so nobody slips through a range between
        two steps. Resources due by the new time appear at the end of the step.
        """
        d = self.n_defenders
        cmd = np.asarray(cmd, dtype=float)
        if cmd.shape != (d, 2):
            raise ValueError(f"step: cmd must have shape ({d}, 2), got {cmd.shape}")
        full = np.zeros((self.n_robots, 2))
        full[:d] = clip_commands(cmd, self.speed[:d], self.turn_rate[:d])
        h = self.cfg.world.dt / self.cfg.world.physics_hz
        caught: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        taken = 0
        goal = self._target_goals(full[:self.n_swat, 0])
        for _ in range(self.cfg.world.physics_hz):
            full[d:] = tg.target_commands(self.pose[d:], goal, self.speed[d:],
                                          self.turn_rate[d:], h)
            self.pose = self.plant.move(self.pose, full, h)
            caught.append(self._capture(goal))
            taken += self._take()
        self.step_count += 1
        self.last_cmd = full  # what each robot was commanded (targets: the last sub-step)
        new = self._generate()
        ids, by, spawned = (np.concatenate(x) for x in zip(*caught))
        return StepEvents(ids, by, spawned, taken, new)

    def _target_goals(self, swat_v: np.ndarray) -> np.ndarray:
        """(T, 2) steering points for this step (waypoints redrawn or moved as needed);
        `swat_v` (S,) the SWATs' speeds this step, which the targets see.

        The waypoints reached are redrawn here, from the world's target stream (the
        intruders' mission, handed to each). The decision is `target_policy`'s when one is
        set (the world server's: each TARGET robot decides in its own process), else the
        team's rule for all targets at once."""
        pos, size = self.pose[self.n_defenders:, :2], self.cfg.world.size
        self.waypoints = tg.refresh_waypoints(pos, self.waypoints, size, self._rng_tgt)
        swats = tg.Swats(self.pose[:self.n_swat, :2], self.pose[:self.n_swat, 2], swat_v)
        if self.target_policy is not None:
            goal, self.waypoints = self.target_policy(swats)
            return goal
        sensing, threat, close = target_ranges(self.cfg)
        goal, self.waypoints = tg.target_goals(pos, self.waypoints, swats, self.pool.pos,
                                               sensing, size, threat, close)
        return goal

    def _capture(self, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Targets within capture range of a SWAT are removed; new ones enter at the border
        and head for their new waypoint (`goal` is updated in place)."""
        d = self.n_defenders
        captor, _ = tg.nearest_within(self.pose[:self.n_swat, :2], self.pose[d:, :2],
                                      self.cfg.ranges.capture)
        hit = np.flatnonzero(captor >= 0)
        if len(hit) == 0:
            return _NONE, _NONE, _NONE
        old = self.target_ids[hit].copy()
        poses, wps = tg.entry_poses(len(hit), self.cfg.world.size, self._rng_tgt,
                                    self.pose[:self.n_swat, :2], ENTRY_CANDIDATES)
        new = np.arange(self.next_target_id, self.next_target_id + len(hit), dtype=np.int64)
        self.next_target_id += len(hit)
        self.pose[d + hit], self.waypoints[hit], self.target_ids[hit] = poses, wps, new
        self.plant.place(d + hit, poses)
        goal[hit] = wps
        self.captures += len(hit)
        return old, captor[hit], new

    def _take(self) -> int:
        """Resources within take range of a target are taken (removed); returns how many."""
        if len(self.pool) == 0:
            return 0
        taker, _ = tg.nearest_within(self.pose[self.n_defenders:, :2], self.pool.pos,
                                     self.cfg.ranges.take)
        n = len(self.pool.remove(taker >= 0))
        self.taken += n
        return n

    def _generate(self) -> int:
        """Resources due by the current time (floor(t / period) in all) enter the pool."""
        n = due_count(self.time, self.cfg.resources.period) - self.pool.generated
        self.pool.add(draw_resources(self.mixture, n, self.cfg.world.size, self._rng_res))
        return max(n, 0)

    # ---- sensing ---------------------------------------------------------------------
    def observe(self) -> Observation:
        """What every defender senses now: the targets and available resources within its
        sensing radius (inclusive). Nothing outside those disks is reported."""
        d = self.n_defenders
        xy, r = self.pose[:d, :2], self.sensing[:d]
        tb, tj, _ = tg.pairs_within(xy, self.pose[d:, :2], r)
        rb, rj, _ = tg.pairs_within(xy, self.pool.pos, r)
        return Observation(
            step=self.step_count, time=self.time, ids=np.arange(d, dtype=np.int64),
            is_scout=self.team[:d] == SCOUT, pose=self.pose[:d].copy(),
            speed=self.speed[:d].copy(), sensing=r.copy(), sensors=np.ones(d, dtype=bool),
            target_by=tb, target_ids=self.target_ids[tj], target_pos=self.pose[d + tj, :2],
            resource_by=rb, resource_ids=self.pool.ids[rj], resource_pos=self.pool.pos[rj])
