"""The `capture` task (target j, SWATs): Apollonius discs and the evader's safe region.

A pursuer at p with speed v_p and an evader at e with speed v_e < v_p reach a point x at
the same time on the Apollonius circle; the evader reaches x first exactly inside the disc

    centre = (e - lam^2 p) / (1 - lam^2),   radius = lam |p - e| / (1 - lam^2),   lam = v_e / v_p.

The evader's safe region is the intersection of its pursuers' discs with the workspace
[0, size]^2: convex, it contains e. Along escape direction u the evader leaves disc i at

    t_i(u) = lam^2 D^2 / (lam^2 c + sqrt(lam^4 c^2 + (1 - lam^2) lam^2 D^2)),   D = |p - e|,
    c = u . (p - e)

(the positive root of |t u|^2 = lam^2 |e + t u - p|^2 in its cancellation-free
form), and the workspace at t_ws(u). Two utilities are built on it (docs/tasks.md):
`CaptureTime` (the default), value * exp(-T(C) / tau) with T(C) the time the evader needs
to reach the farthest point of its safe region, monotone but not submodular; and
`Capture`, the facility-location form f(C) = value * mean_u max_{i in C} (1 - min(t_i,
t_ws) / t_ws), monotone and submodular. A pursuer not faster than the evader bounds
nothing. Metres, seconds.
"""
from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from swarm import numerics as nm
from swarm.config import ScenarioCfg
from swarm.errors import ProblemError
from swarm.model.utility import RobotTable, Utility, register
from swarm.model.validate import as_float, as_int, as_point, need, positive_field, reject_unknown
from swarm.tasks.kind import Places, Point, TaskKind, nearest_ranked
from swarm.world.view import DefenderView

MIN_RAYS = 4
_EPS = 1e-9


@functools.lru_cache(maxsize=8)
def escape_directions(n_rays: int) -> np.ndarray:
    """(n, 2) unit vectors at angles 2 pi k / n: the sampled escape directions (one
    read-only array per n, shared: every capture task of every step asks for it)."""
    a = 2.0 * np.pi * np.arange(n_rays) / n_rays
    sin_a, cos_a = nm.sincos(a)
    dirs = np.stack([cos_a, sin_a], axis=1)
    dirs.flags.writeable = False
    return dirs


def workspace_exit(e: np.ndarray, dirs: np.ndarray, size: float) -> np.ndarray:
    """(n,) distance from e (inside [0, size]^2) to the border along each direction, metres."""
    with np.errstate(divide="ignore", invalid="ignore"):
        far = np.where(dirs > 0, size, 0.0)
        t = np.where(np.abs(dirs) > 1e-12, (far - e) / dirs, np.inf)
    return np.maximum(np.min(t, axis=1), 0.0)


def apollonius_disc(p: np.ndarray, v_p: float, e: np.ndarray,
                    v_e: float) -> tuple[np.ndarray, float]:
    """(centre (2,), radius) of the disc where the evader arrives first; needs v_e < v_p."""
    lam = v_e / v_p
    k = 1.0 - lam * lam
    return (e - lam * lam * p) / k, lam * float(nm.norm2(p - e)) / k


def live_rays(evader: tuple[float, float], rays: int,
              size: float) -> tuple[np.ndarray, np.ndarray]:
    """(directions (n, 2), workspace exit distances (n,)) of the `rays` sampled escape
    directions, less those that point straight out of the workspace (they do not count)."""
    dirs = escape_directions(rays)
    t_ws = workspace_exit(np.asarray(evader, dtype=float), dirs, size)
    live = t_ws > _EPS
    return dirs[live], t_ws[live]


def pursuer_ratio(speed: np.ndarray, v_e: float) -> np.ndarray:
    """(P,) lam = v_e / v_p, NaN where the pursuer is not strictly faster (or unknown)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = v_e / np.asarray(speed, dtype=float)
    return np.where(np.isfinite(lam) & (lam < 1.0) & (lam >= 0.0), lam, np.nan)


def disc_exit(e: np.ndarray, v_e: float, pos: np.ndarray, speed: np.ndarray,
              dirs: np.ndarray) -> np.ndarray:
    """(P, n) distance from e along each direction to the boundary of each pursuer's
    Apollonius disc; inf for a pursuer that is not faster or has no known state."""
    lam = pursuer_ratio(speed, v_e)[:, None]
    w = pos - e  # (P, 2)
    # element by element (not a matrix product), so a pursuer's row does not depend on the
    # other rows: a utility may compute its rows lazily and get the same numbers
    d2 = (w[:, 0] * w[:, 0] + w[:, 1] * w[:, 1])[:, None]
    c = w[:, :1] * dirs[None, :, 0] + w[:, 1:] * dirs[None, :, 1]  # (P, n)
    l2 = lam * lam
    root = np.sqrt(l2 * l2 * c * c + (1.0 - l2) * l2 * d2)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where((d2 > 0.0) & (l2 > 0.0), l2 * d2 / (l2 * c + root), 0.0)
    valid = np.isfinite(lam) & np.all(np.isfinite(pos), axis=1)[:, None]
    return np.where(valid & np.isfinite(t), t, np.inf)


def safe_extent(e: np.ndarray, v_e: float, pos: np.ndarray, speed: np.ndarray, size: float,
                dirs: np.ndarray) -> np.ndarray:
    """(n,) t_safe(u): how far the evader runs along u before a pursuer or the border."""
    t_ws = workspace_exit(e, dirs, size)
    if len(pos) == 0:
        return t_ws
    return np.minimum(np.min(disc_exit(e, v_e, pos, speed, dirs), axis=0), t_ws)


def safe_region_far_point(evader: np.ndarray, evader_speed: float, pos: np.ndarray,
                          speed: np.ndarray, size: float) -> np.ndarray:
    """(2,) the point of the safe region (discs of the faster pursuers, within the
    workspace) farthest from the evader: its best escape point (Isaacs 1965), exactly.

    The farthest point of a convex compact set from e is an extreme point, so it is among:
    the square's corners, each disc's point farthest from e, disc-disc and disc-wall
    boundary intersections; keep those inside every disc and the square.
    """
    e = np.clip(np.asarray(evader, dtype=float), 0.0, size)
    v = np.asarray(speed, dtype=float)
    ok = np.isfinite(pursuer_ratio(v, evader_speed)) & np.all(np.isfinite(pos), axis=1)
    lam = evader_speed / v[ok]
    k = 1.0 - lam * lam
    centre = (e - (lam * lam)[:, None] * pos[ok]) / k[:, None]
    radius = lam * nm.norm2(pos[ok] - e) / k
    if np.any(radius <= _EPS):
        return e
    away = centre - e
    norm = np.maximum(nm.norm2(away), _EPS)[:, None]
    pts = np.concatenate([
        np.array([[0.0, 0.0], [size, 0.0], [0.0, size], [size, size]]), e[None],
        centre + radius[:, None] * away / norm,
        _circle_walls(centre, radius, size), _circle_pairs(centre, radius)])
    tol = 1e-7 * max(size, 1.0)
    inside = np.all((pts >= -tol) & (pts <= size + tol), axis=1)
    gap = nm.hypot(pts[:, None, 0] - centre[None, :, 0], pts[:, None, 1] - centre[None, :, 1])
    inside &= np.all(gap <= radius[None] + tol, axis=1)
    pts = pts[inside]
    return np.clip(pts[np.argmax(nm.norm2(pts - e))], 0.0, size)


def _circle_walls(c: np.ndarray, r: np.ndarray, size: float) -> np.ndarray:
    """Points where the circles (c, r) cross the lines x = 0, x = size, y = 0, y = size."""
    out = []
    for axis, wall in itertools.product((0, 1), (0.0, size)):
        h = r * r - (wall - c[:, axis]) ** 2
        hit = h >= 0.0
        root = np.sqrt(h[hit])
        for s in (-1.0, 1.0):
            p = np.empty((int(hit.sum()), 2))
            p[:, axis], p[:, 1 - axis] = wall, c[hit, 1 - axis] + s * root
            out.append(p)
    return np.concatenate(out)


def _circle_pairs(c: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Intersection points of every pair of circles (c, r)."""
    i, j = np.triu_indices(len(r), k=1)
    delta = c[j] - c[i]
    d = nm.norm2(delta)
    hit = (d > _EPS) & (d <= r[i] + r[j]) & (d >= np.abs(r[i] - r[j]))
    i, j, delta, d = i[hit], j[hit], delta[hit], d[hit]
    a = (r[i] ** 2 - r[j] ** 2 + d * d) / (2.0 * d)
    h = np.sqrt(np.maximum(r[i] ** 2 - a * a, 0.0))
    mid = c[i] + (a / d)[:, None] * delta
    perp = np.stack([-delta[:, 1], delta[:, 0]], axis=1) / d[:, None]
    return np.concatenate([mid + h[:, None] * perp, mid - h[:, None] * perp])


def capture_time_estimate(evader: np.ndarray, evader_speed: float, pos: np.ndarray,
                          speed: np.ndarray, size: float) -> float:
    """Seconds the evader needs to reach the farthest point of its safe region: the time
    it can survive when the pursuers close in. Monotone non-increasing in the pursuers
    but NOT submodular, hence not the utility (docs/tasks.md)."""
    e = np.clip(np.asarray(evader, dtype=float), 0.0, size)
    far = safe_region_far_point(e, evader_speed, pos, speed, size)
    dist = float(nm.norm2(far - e))
    return dist / evader_speed if dist > 0.0 else 0.0


def _repeated(x: np.ndarray, k: int) -> np.ndarray:
    """A read-only (k,) + x.shape view of k copies of the C-contiguous array x."""
    out = np.ndarray((k,) + x.shape, x.dtype, buffer=x, strides=(0,) + x.strides)
    out.flags.writeable = False
    return out


@dataclass(frozen=True, eq=False)
class Capture:
    """f(C) = value * (1 - mean_u t_safe,C(u) / t_ws(u)) over the sampled escape rays."""

    kind: ClassVar[str] = "capture"
    v: float  # value of capturing this target
    evader: tuple[float, float]  # target position, metres
    evader_speed: float  # m/s
    size: float  # workspace side, metres
    rays: int  # sampled escape directions
    pos: np.ndarray = field(repr=False)  # (N, 2) robot positions (the RobotTable's)
    speed: np.ndarray = field(repr=False)  # (N,) robot speeds
    # (N, n) per-robot ray coverage, row r computed when robot r is first evaluated (a
    # utility is built for every robot of the table, but only a few can capture)
    _cover: np.ndarray = field(init=False, repr=False)
    _known: np.ndarray = field(init=False, repr=False)
    _dirs: np.ndarray = field(init=False, repr=False)
    _t_ws: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        dirs, t_ws = live_rays(self.evader, self.rays, self.size)
        object.__setattr__(self, "_dirs", dirs)
        object.__setattr__(self, "_t_ws", t_ws)
        object.__setattr__(self, "_cover", np.zeros((len(self.pos), len(dirs))))
        object.__setattr__(self, "_known", np.zeros(len(self.pos), dtype=bool))

    def cover(self, members: np.ndarray) -> np.ndarray:
        """(len(members), n) coverage rows: 1 - t_safe / t_ws per live escape ray."""
        m = np.asarray(members, dtype=np.int64)
        todo = m[~self._known[m]]
        if len(todo):
            todo = np.unique(todo)
            t = disc_exit(np.asarray(self.evader, dtype=float), self.evader_speed,
                          self.pos[todo], self.speed[todo], self._dirs)
            self._cover[todo] = 1.0 - np.minimum(t, self._t_ws) / self._t_ws
            self._known[todo] = True
        return self._cover[m]

    def value(self, members: np.ndarray) -> float:
        if len(members) == 0 or self._cover.shape[1] == 0:
            return 0.0
        return self.v * float(np.mean(np.max(self.cover(members), axis=0)))

    def values(self, pool: np.ndarray, masks: np.ndarray) -> np.ndarray:
        """`value` of each row's members (swarm.model.utility.batch_values)."""
        if len(pool) == 0 or self._cover.shape[1] == 0:
            return np.zeros(len(masks))
        cover = self.cover(pool)
        best = np.max(_repeated(cover, len(masks)), axis=1,
                      initial=0.0, where=masks[:, :, None])
        return np.where(masks.any(axis=1), self.v * np.mean(best, axis=1), 0.0)

    def time_estimate(self, members: np.ndarray) -> float:
        """capture_time_estimate for this coalition, seconds (reporting and motion)."""
        m = np.asarray(members, dtype=np.int64)
        return capture_time_estimate(np.asarray(self.evader), self.evader_speed,
                                     self.pos[m], self.speed[m], self.size)

    def to_json(self, robots: RobotTable) -> dict[str, Any]:
        return {"kind": self.kind, "value": self.v, "evader": list(self.evader),
                "evader_speed": self.evader_speed, "size": self.size, "rays": self.rays}


@dataclass(frozen=True, eq=False)
class CaptureTime:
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
    than apart: monotone, not submodular."""

    kind: ClassVar[str] = "capture_time"
    v: float  # value of capturing this target
    evader: tuple[float, float]  # target position, metres
    evader_speed: float  # m/s
    size: float  # workspace side, metres
    capture_range: float  # metres
    tau: float  # seconds: a capture T seconds away is worth exp(-T / tau) of one now
    rays: int  # sampled escape directions
    pos: np.ndarray = field(repr=False)  # (N, 2) robot positions (the RobotTable's)
    speed: np.ndarray = field(repr=False)  # (N,) robot speeds
    # (N, n) per-robot exit distance along each live ray (inf: no bound), 0 rows for a
    # robot within capture range; row r computed when robot r is first evaluated
    _exit: np.ndarray = field(init=False, repr=False)
    _known: np.ndarray = field(init=False, repr=False)
    _dirs: np.ndarray = field(init=False, repr=False)
    _t_ws: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        dirs, t_ws = live_rays(self.evader, self.rays, self.size)
        object.__setattr__(self, "_dirs", dirs)
        object.__setattr__(self, "_t_ws", t_ws)
        object.__setattr__(self, "_exit", np.full((len(self.pos), len(dirs)), np.inf))
        object.__setattr__(self, "_known", np.zeros(len(self.pos), dtype=bool))

    def exits(self, members: np.ndarray) -> np.ndarray:
        """(len(members), n) how far the evader runs along each ray before member i's disc
        (taken from its capture front) stops it, metres."""
        m = np.asarray(members, dtype=np.int64)
        todo = m[~self._known[m]]
        if len(todo):
            todo = np.unique(todo)
            e = np.asarray(self.evader, dtype=float)
            pos = self.pos[todo]
            gap = nm.norm2(e - pos)
            with np.errstate(divide="ignore", invalid="ignore"):
                front = pos + (self.capture_range / gap)[:, None] * (e - pos)
            t = disc_exit(e, self.evader_speed, front, self.speed[todo], self._dirs)
            t[gap <= self.capture_range] = 0.0  # within capture range: caught now
            self._exit[todo] = t
            self._known[todo] = True
        return self._exit[m]

    def time_to_capture(self, members: np.ndarray) -> float:
        """T(C) in seconds (inf when no member is faster than the evader).

        The hot path of every capture task's evaluation: ndarray methods rather than the
        np.* wrappers, one row taken as it is (exit distances hold no NaN, so "some ray is
        bounded" is "the smallest is finite")."""
        if len(members) == 0 or len(self._dirs) == 0:
            return math.inf
        m = np.asarray(members, dtype=np.int64)
        ex = self._exit[m] if self._known[m].all() else self.exits(m)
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
        if len(pool) == 0 or len(self._dirs) == 0:
            return np.zeros(len(masks))
        ex = self.exits(pool)
        t = np.min(_repeated(ex, len(masks)), axis=1, initial=np.inf,
                   where=masks[:, :, None])
        caught = np.isfinite(t).any(axis=1)
        worst = np.max(np.minimum(t, self._t_ws), axis=1) / self.evader_speed
        return np.where(caught, self.v * nm.exp(-worst / self.tau), 0.0)

    def to_json(self, robots: RobotTable) -> dict[str, Any]:
        return {"kind": self.kind, "value": self.v, "evader": list(self.evader),
                "evader_speed": self.evader_speed, "size": self.size,
                "capture_range": self.capture_range, "tau": self.tau, "rays": self.rays}


def make_capture_time(value: float, evader: tuple[float, float], evader_speed: float,
                      size: float, capture_range: float, tau: float, robots: RobotTable,
                      rays: int = 32) -> CaptureTime:
    """A CaptureTime utility over the robot table's positions and speeds."""
    return CaptureTime(float(value), (float(evader[0]), float(evader[1])),
                       float(evader_speed), float(size), float(capture_range), float(tau),
                       int(rays), robots.pos, robots.speed)


@register("capture_time")
def _parse_capture_time(spec: dict[str, Any], robots: RobotTable, where: str) -> Utility:
    reject_unknown(spec, {"kind", "value", "evader", "evader_speed", "size", "capture_range",
                          "tau", "rays"}, where)
    v = as_float(need(spec, "value", where), f"{where}.value", minimum=0.0)
    size = positive_field(spec, "size", where)
    ex, ey = as_point(need(spec, "evader", where), f"{where}.evader")
    if not (0.0 <= ex <= size and 0.0 <= ey <= size):
        raise ProblemError(f"{where}.evader", f"must lie in the workspace [0, {size}]^2")
    ve = as_float(need(spec, "evader_speed", where), f"{where}.evader_speed", minimum=0.0)
    rc = as_float(need(spec, "capture_range", where), f"{where}.capture_range", minimum=0.0)
    tau = positive_field(spec, "tau", where)
    rays = as_int(need(spec, "rays", where), f"{where}.rays", minimum=MIN_RAYS)
    return make_capture_time(v, (ex, ey), ve, size, rc, tau, robots, rays)


def make_capture(value: float, evader: tuple[float, float], evader_speed: float, size: float,
                 robots: RobotTable, rays: int = 32) -> Capture:
    """A Capture utility over the robot table's positions and speeds."""
    return Capture(float(value), (float(evader[0]), float(evader[1])), float(evader_speed),
                   float(size), int(rays), robots.pos, robots.speed)


@register("capture")
def _parse_capture(spec: dict[str, Any], robots: RobotTable, where: str) -> Utility:
    reject_unknown(spec, {"kind", "value", "evader", "evader_speed", "size", "rays"}, where)
    v = as_float(need(spec, "value", where), f"{where}.value", minimum=0.0)
    size = positive_field(spec, "size", where)
    ex, ey = as_point(need(spec, "evader", where), f"{where}.evader")
    if not (0.0 <= ex <= size and 0.0 <= ey <= size):
        raise ProblemError(f"{where}.evader", f"must lie in the workspace [0, {size}]^2")
    ve = as_float(need(spec, "evader_speed", where), f"{where}.evader_speed", minimum=0.0)
    rays = as_int(need(spec, "rays", where), f"{where}.rays", minimum=MIN_RAYS)
    return make_capture(v, (ex, ey), ve, size, robots, rays)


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
