"""The `capture` task (target j, SWATs): two utilities on the evader's safe region.

The geometry (Apollonius discs, the safe region, escape rays) is `swarm.tasks.apollonius`.
Two utilities are built on it (docs/tasks.md), sharing one base (`CaptureUtility`: the
evader, the workspace, the sampled rays, the robot table, per-robot rows computed when a
robot is first evaluated) and one parser of the fields they share: `CaptureTime` (the
default), value * exp(-T(C) / tau) with T(C) the time the evader needs to reach the
farthest point of its safe region, monotone but not submodular; and `Capture`, the
facility-location form f(C) = value * mean_u max_{i in C} (1 - min(t_i, t_ws) / t_ws),
monotone and submodular. Metres, seconds.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from swarm import numerics as nm
from swarm.config import ScenarioCfg
from swarm.errors import ProblemError
from swarm.model.utility import RobotTable, Utility, register
from swarm.model.validate import as_float, as_int, as_point, need, positive_field, reject_unknown
from swarm.tasks.apollonius import (
    MIN_RAYS,
    disc_exit,
    live_rays,
    safe_region_far_point,
)
from swarm.tasks.task_kind import Places, Point, TaskKind, nearest_ranked
from swarm.world.view import DefenderView


def _repeated(x: np.ndarray, k: int) -> np.ndarray:
    """A read-only (k,) + x.shape view of k copies of the C-contiguous array x."""
    out = np.ndarray((k,) + x.shape, x.dtype, buffer=x, strides=(0,) + x.strides)
    out.flags.writeable = False
    return out


@dataclass(frozen=True, eq=False, kw_only=True)
class CaptureUtility:
    """What both capture utilities hold: the evader, the workspace, the sampled escape rays
    that leave it alive (`live_rays`), the robot table's positions and speeds, and one row
    per robot over those rays, computed (`_row_values`) when the robot is first evaluated:
    a utility is built for every robot of the table, but only a few can capture. A problem
    built from a view names those few (`expect`: the task's capable set), and the first
    miss computes all their rows in one call."""

    kind: ClassVar[str]
    UNKNOWN: ClassVar[float]  # a row's entries before it is computed
    v: float  # value of capturing this target
    evader: tuple[float, float]  # target position, metres
    evader_speed: float  # m/s
    size: float  # workspace side, metres
    rays: int  # sampled escape directions
    pos: np.ndarray = field(repr=False)  # (N, 2) robot positions (the RobotTable's)
    speed: np.ndarray = field(repr=False)  # (N,) robot speeds
    _rows: np.ndarray = field(init=False, repr=False)  # (N, n) over the live rays
    _known: np.ndarray = field(init=False, repr=False)
    _expected: np.ndarray = field(init=False, repr=False)  # robots `expect` named
    _dirs: np.ndarray = field(init=False, repr=False)
    _t_ws: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        dirs, t_ws = live_rays(self.evader, self.rays, self.size)
        object.__setattr__(self, "_dirs", dirs)
        object.__setattr__(self, "_t_ws", t_ws)
        object.__setattr__(self, "_rows", np.full((len(self.pos), len(dirs)), self.UNKNOWN))
        object.__setattr__(self, "_known", np.zeros(len(self.pos), dtype=bool))
        object.__setattr__(self, "_expected", np.zeros(0, dtype=np.int64))

    def expect(self, robots: np.ndarray) -> None:
        """Say which robots may be evaluated (a problem's capable set of the task): the
        first miss computes all their rows in one vectorised call, instead of one call a
        robot. A hint only: a robot's row does not depend on the others', so the numbers
        are the same, and a robot not named still gets its row when it is evaluated."""
        object.__setattr__(self, "_expected", np.asarray(robots, dtype=np.int64))

    def rows(self, members: np.ndarray) -> np.ndarray:
        """(len(members), n): the members' rows, those not yet known computed now (with
        the expected robots' rows: `expect`)."""
        m = np.asarray(members, dtype=np.int64)
        todo = m[~self._known[m]]
        if len(todo):  # (a robot listed twice gets its row twice: rows are elementwise)
            if len(self._expected):
                need = np.zeros(len(self._known), dtype=bool)
                need[todo] = True
                need[self._expected] = True
                need &= ~self._known
                todo = np.flatnonzero(need)  # increasing, each robot once
            self._rows[todo] = self._row_values(todo)
            self._known[todo] = True
        return self._rows[m]

    def _row_values(self, robots: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def to_json(self, robots: RobotTable) -> dict[str, Any]:
        return {"kind": self.kind, "value": self.v, "evader": list(self.evader),
                "evader_speed": self.evader_speed, "size": self.size, "rays": self.rays}


@dataclass(frozen=True, eq=False, kw_only=True)
class Capture(CaptureUtility):
    """f(C) = value * (1 - mean_u t_safe,C(u) / t_ws(u)) over the sampled escape rays; a
    robot's row is its coverage of each ray, 1 - t_safe / t_ws."""

    kind: ClassVar[str] = "capture"
    UNKNOWN: ClassVar[float] = 0.0

    def _row_values(self, robots: np.ndarray) -> np.ndarray:
        t = disc_exit(np.asarray(self.evader, dtype=float), self.evader_speed,
                      self.pos[robots], self.speed[robots], self._dirs)
        return 1.0 - np.minimum(t, self._t_ws) / self._t_ws

    def value(self, members: np.ndarray) -> float:
        if len(members) == 0 or self._rows.shape[1] == 0:
            return 0.0
        return self.v * float(np.mean(np.max(self.rows(members), axis=0)))

    def values(self, pool: np.ndarray, masks: np.ndarray) -> np.ndarray:
        """`value` of each row's members (swarm.model.utility.batch_values)."""
        if len(pool) == 0 or self._rows.shape[1] == 0:
            return np.zeros(len(masks))
        cover = self.rows(pool)
        best = np.max(_repeated(cover, len(masks)), axis=1,
                      initial=0.0, where=masks[:, :, None])
        return np.where(masks.any(axis=1), self.v * np.mean(best, axis=1), 0.0)



@dataclass(frozen=True, eq=False, kw_only=True)
class CaptureTime(CaptureUtility):
    """f(C) = value * exp(-T(C) / tau): the value of a capture, discounted by the time T(C)
    the coalition needs to make it (docs/tasks.md, "capture: the time to capture").

    T(C) is the time the evader needs to reach the farthest point of its safe region, the
    intersection of the coalition's Apollonius discs with the workspace, over the sampled
    escape rays: T(C) = max_u min(t_ws(u), min_i t_i(u)) / v_e. Under parallel pursuit the
    safe region only shrinks, so capture comes no later (Petrosjan). Each pursuer's disc is
    taken from the point `capture_range` metres in front of it, towards the evader (it
    captures from there); a pursuer already that close gives T = 0. In the bounded
    workspace a strictly faster pursuer always encloses the evader against the walls;
    pursuers from different sides enclose it far sooner, so they are worth more together
    than apart: monotone, not submodular. A robot's row is its exit distance along each
    live ray (inf: no bound; 0 within capture range)."""

    kind: ClassVar[str] = "capture_time"
    UNKNOWN: ClassVar[float] = math.inf
    capture_range: float  # metres
    tau: float  # seconds: a capture T seconds away is worth exp(-T / tau) of one now

    def _row_values(self, robots: np.ndarray) -> np.ndarray:
        e = np.asarray(self.evader, dtype=float)
        pos = self.pos[robots]
        gap = nm.norm2(e - pos)
        with np.errstate(divide="ignore", invalid="ignore"):
            front = pos + (self.capture_range / gap)[:, None] * (e - pos)
        t = disc_exit(e, self.evader_speed, front, self.speed[robots], self._dirs)
        t[gap <= self.capture_range] = 0.0  # within capture range: caught now
        return t

    def time_to_capture(self, members: np.ndarray) -> float:
        """T(C) in seconds (inf when no member is faster than the evader).

        The hot path of every capture task's evaluation: ndarray methods rather than the
        np.* wrappers, one row taken as it is (exit distances hold no NaN, so "some ray is
        bounded" is "the smallest is finite")."""
        if len(members) == 0 or len(self._dirs) == 0:
            return math.inf
        m = np.asarray(members, dtype=np.int64)
        ex = self._rows[m] if self._known[m].all() else self.rows(m)
        t = ex[0] if len(m) == 1 else ex.min(axis=0)
        if t.min() == math.inf:
            return math.inf
        return float(np.minimum(t, self._t_ws).max()) / self.evader_speed

    def value(self, members: np.ndarray) -> float:
        if len(members) == 0:
            return 0.0
        t = self.time_to_capture(members)
        return 0.0 if not math.isfinite(t) else self.v * nm.exp1(-t / self.tau)

    def values(self, pool: np.ndarray, masks: np.ndarray) -> np.ndarray:
        """`value` of each row's members (swarm.model.utility.batch_values)."""
        return CaptureTime.values_many([(self, pool, masks)])[0]

    @staticmethod
    def values_many(requests: Sequence[tuple[CaptureTime, np.ndarray, np.ndarray]],
                    ) -> list[np.ndarray]:
        """`values(pool, masks)` of each request (swarm.model.utility.batch_values_many),
        with one `exp` over all of them: elementwise, so the same bits as one call each,
        without the fixed cost of an `exp` per request (about 30 numpy calls)."""
        if not requests:
            return []
        caught, exponent = [], []
        for u, pool, masks in requests:
            if len(pool) == 0 or len(u._dirs) == 0:
                caught.append(np.zeros(len(masks), dtype=bool))
                exponent.append(np.zeros(len(masks)))
                continue
            t = np.min(_repeated(u.rows(pool), len(masks)), axis=1, initial=np.inf,
                       where=masks[:, :, None])
            caught.append(np.isfinite(t).any(axis=1))
            worst = np.max(np.minimum(t, u._t_ws), axis=1) / u.evader_speed
            exponent.append(-worst / u.tau)
        e = nm.exp(np.concatenate(exponent))
        cuts = np.cumsum([len(x) for x in exponent])[:-1]
        return [np.where(c, u.v * x, 0.0)
                for (u, _, _), c, x in zip(requests, caught, np.split(e, cuts), strict=True)]

    def to_json(self, robots: RobotTable) -> dict[str, Any]:
        return {"kind": self.kind, "value": self.v, "evader": list(self.evader),
                "evader_speed": self.evader_speed, "size": self.size,
                "capture_range": self.capture_range, "tau": self.tau, "rays": self.rays}


def make_capture_time(value: float, evader: tuple[float, float], evader_speed: float,
                      size: float, capture_range: float, tau: float, robots: RobotTable,
                      rays: int = 32) -> CaptureTime:
    """A CaptureTime utility over the robot table's positions and speeds."""
    return CaptureTime(v=float(value), evader=(float(evader[0]), float(evader[1])),
                       evader_speed=float(evader_speed), size=float(size),
                       capture_range=float(capture_range), tau=float(tau), rays=int(rays),
                       pos=robots.pos, speed=robots.speed)


def make_capture(value: float, evader: tuple[float, float], evader_speed: float, size: float,
                 robots: RobotTable, rays: int = 32) -> Capture:
    """A Capture utility over the robot table's positions and speeds."""
    return Capture(v=float(value), evader=(float(evader[0]), float(evader[1])),
                   evader_speed=float(evader_speed), size=float(size), rays=int(rays),
                   pos=robots.pos, speed=robots.speed)


COMMON_FIELDS = {"kind", "value", "evader", "evader_speed", "size", "rays"}


def _common(spec: dict[str, Any], where: str,
            extra: set[str]) -> tuple[float, tuple[float, float], float, float, int]:
    """The fields both capture kinds share, checked: value, evader, its speed, the
    workspace side and the rays (`extra`: the kind's own fields, also allowed)."""
    reject_unknown(spec, COMMON_FIELDS | extra, where)
    v = as_float(need(spec, "value", where), f"{where}.value", minimum=0.0)
    size = positive_field(spec, "size", where)
    ex, ey = as_point(need(spec, "evader", where), f"{where}.evader")
    if not (0.0 <= ex <= size and 0.0 <= ey <= size):
        raise ProblemError(f"{where}.evader", f"must lie in the workspace [0, {size}]^2")
    ve = as_float(need(spec, "evader_speed", where), f"{where}.evader_speed", minimum=0.0)
    rays = as_int(need(spec, "rays", where), f"{where}.rays", minimum=MIN_RAYS)
    return v, (ex, ey), ve, size, rays


@register("capture_time")
def _parse_capture_time(spec: dict[str, Any], robots: RobotTable, where: str) -> Utility:
    v, evader, ve, size, rays = _common(spec, where, {"capture_range", "tau"})
    rc = as_float(need(spec, "capture_range", where), f"{where}.capture_range", minimum=0.0)
    tau = positive_field(spec, "tau", where)
    return make_capture_time(v, evader, ve, size, rc, tau, robots, rays)


@register("capture")
def _parse_capture(spec: dict[str, Any], robots: RobotTable, where: str) -> Utility:
    v, evader, ve, size, rays = _common(spec, where, set())
    return make_capture(v, evader, ve, size, robots, rays)


# ---------------------------------------------------------------- the kind

CAPTURE_RAYS = 32  # sampled escape directions of a capture utility


def capture_value(target: np.ndarray, resources: np.ndarray, target_speed: float,
                  horizon: float) -> float:
    """1 + exp(-d / (v_t * horizon)): one capture, plus the threat of a target d metres
    from the nearest known available resource (about the chance it takes it in time)."""
    if len(resources) == 0 or target_speed <= 0.0:
        return 1.0
    d = float(np.min(nm.norm2(resources - target)))
    return 1.0 + nm.exp1(-d / (target_speed * horizon))


def capture_goals(evader: np.ndarray, evader_speed: float, pos: np.ndarray, speed: np.ndarray,
                  size: float) -> np.ndarray:
    """(m, 2) parallel-pursuit goals: the point where each pursuer's Apollonius circle
    meets the ray from the evader to the farthest point of its safe region. Both reach that
    point at the same time, so the line of sight keeps its direction and every Apollonius
    disc is contained in the previous one (Petrosjan 1993). A pursuer that is not faster,
    or an evader with nowhere to go, gets pure pursuit (the evader's position)."""
    e = np.clip(np.asarray(evader, dtype=float), 0.0, size)
    goals = np.tile(e, (len(pos), 1))
    far = safe_region_far_point(e, evader_speed, pos, speed, size)
    dist = float(nm.norm2(far - e))
    if dist <= 1e-9 or len(pos) == 0:
        return goals
    u = (far - e) / dist
    t = disc_exit(e, evader_speed, pos, speed, u[None])[:, 0]
    ok = np.isfinite(t)
    goals[ok] = e + t[ok, None] * u
    return goals


def _refs(view: DefenderView) -> list[int]:
    return [int(t) for t in view.target_ids.tolist()]


def _utilities(view: DefenderView, cfg: ScenarioCfg, table: RobotTable) -> list[Utility]:
    """One utility per seen target: `tasks.capture_utility` "time" (`CaptureTime`, the
    default) or "safe_region" (`Capture`, the submodular mean over escape rays)."""
    out: list[Utility] = []
    for tp in view.target_pos:
        e = np.clip(tp, 0.0, view.size)
        v = capture_value(e, view.resources, view.target_speed, cfg.tasks.horizon)
        if cfg.tasks.capture_utility == "safe_region":
            out.append(make_capture(v, tuple(e), view.target_speed, view.size, table,
                                    CAPTURE_RAYS))
        else:
            out.append(make_capture_time(v, tuple(e), view.target_speed, view.size,
                                         cfg.ranges.capture, cfg.tasks.horizon, table,
                                         CAPTURE_RAYS))
    return out


def _capable(view: DefenderView, cfg: ScenarioCfg) -> list[list[int]]:
    return nearest_ranked(view.pose[:, :2], view.target_pos, cfg.tasks.capture_reach,
                          cfg.tasks.max_capture)


def _goals(view: DefenderView, ref: int, members: np.ndarray, cfg: ScenarioCfg,
           utility: Utility | None) -> np.ndarray | None:
    hit = np.flatnonzero(view.target_ids == ref)
    if len(hit):
        e = view.target_pos[hit[0]]
    elif isinstance(utility, (Capture, CaptureTime)):  # out of sight: its last known place
        e = np.asarray(utility.evader)
    else:
        return None
    return capture_goals(e, view.target_speed, view.pose[members, :2], view.speed[members],
                         view.size)


def _place(ref: int, places: Places) -> Point | None:
    xy = places.targets.get(ref)
    return None if xy is None else (float(xy[0]), float(xy[1]))


# capture target t -> task id 1000 + t
KIND = TaskKind("capture", "swat", 1000, 2 ** 40, _refs, _utilities, _capable, _goals, _place)
