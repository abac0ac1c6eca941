"""TARGET behaviour (paper section II.B) and the range queries the world is built on.

A TARGET explores by random waypoints; when it senses an available resource it heads for
the nearest one by the straight line (the workspace is free, so that is the shortest
path) and takes it within the take range. It evades only the SWATs that threaten it, not
every SWAT in sight (docs/world.md, "TARGET behaviour"): a SWAT threatens it when it is
within the threat radius r (`ranges.threat`, 7.5 m: its sensing) and drives towards it (moving, heading
within 60 degrees of the target), or when it is closer than `close` (the capture range
plus a metre) whatever it does. So a standing SWAT is slipped past at a little more than
capture range, and a resource that no SWAT guards closely is lost. The rule that blends
pull and evasion:

    h = u_res + sum_j k_flee * (1 - d_j / r) * (p - s_j) / d_j

over the threatening SWATs j, with u_res the unit vector to the nearest seen resource
(zero when none is seen). With no threat the target drives straight to the resource (or
its waypoint); otherwise it drives along h. With k_flee = 3, one SWAT closer than 2r/3
outweighs the pull of a resource. Units: metres, seconds, radians.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarm import numerics as nm
from swarm.world.kinematics import goto

K_FLEE = 3.0  # weight of the repulsion from one SWAT at zero distance
WAYPOINT_TOL = 1.0  # a waypoint this close is reached and redrawn, metres
FLEE_LOOKAHEAD = 2.0  # distance of the steering point along h while fleeing, metres


CHASE_COS = 0.5  # a moving SWAT heading within 60 degrees of a target chases it
MOVING = 0.05  # m/s: a SWAT slower than this stands


@dataclass(frozen=True)
class Swats:
    """What a target sees of the SWATs: positions (S, 2), headings (S,), speeds (S,)."""

    xy: np.ndarray
    heading: np.ndarray
    speed: np.ndarray


BRUTE_PAIRS = 20_000  # below this many point pairs a dense distance matrix beats a k-d tree


def _dense(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(len(a), len(b)) Euclidean distances."""
    dx = np.subtract.outer(a[:, 0], b[:, 0])
    dy = np.subtract.outer(a[:, 1], b[:, 1])
    dx *= dx
    dy *= dy
    dx += dy
    return np.sqrt(dx, out=dx)


def nearest_within(points: np.ndarray, query: np.ndarray,
                   radius: float) -> tuple[np.ndarray, np.ndarray]:
    """For each query point, the index of the nearest point within `radius` (or -1) and its
    distance (inf when none); `radius` is inclusive."""
    if len(points) == 0 or len(query) == 0:
        return np.full(len(query), -1, dtype=np.int64), np.full(len(query), np.inf)
    if len(points) * len(query) <= BRUTE_PAIRS:
        dist = _dense(query, points)
        i = np.argmin(dist, axis=1)
        d = dist[np.arange(len(query)), i]
    else:
        # cKDTree's bound is strict, and its distances are its own compiled code's (which
        # may fuse a multiply-add): search a little wider, then judge by `_dense`'s formula
        # scipy here, not at the top: half a second of a process's start-up
        from scipy.spatial import cKDTree
        wide = np.nextafter(radius * nm.SEARCH_SLACK, np.inf)
        _, i = cKDTree(points).query(query, k=1, distance_upper_bound=wide)
        hit = i < len(points)
        d = np.full(len(query), np.inf)
        d[hit] = nm.norm2(query[hit] - points[i[hit]])
    found = np.isfinite(d) & (d <= radius)
    return np.where(found, i, -1).astype(np.int64), np.where(found, d, np.inf)


def pairs_within(a: np.ndarray, b: np.ndarray, radius: np.ndarray,
                 dense_up_to: int = BRUTE_PAIRS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All pairs (i, j, d) with |a_i - b_j| = d <= radius[i], sorted by (i, j): from a dense
    distance matrix up to `dense_up_to` pairs, from a k-d tree's candidates beyond (the same
    pairs and distances either way)."""
    if len(a) == 0 or len(b) == 0:
        return np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0)
    if len(a) * len(b) <= dense_up_to:
        dist = _dense(a, b)
        i, j = np.nonzero(dist <= radius[:, None])
        return i.astype(np.int64), j.astype(np.int64), dist[i, j]
    # scipy here, not at the top: half a second of a process's start-up
    from scipy.spatial import cKDTree
    wide = float(np.max(radius)) * nm.SEARCH_SLACK
    sdm = cKDTree(a).sparse_distance_matrix(cKDTree(b), wide,
                                            output_type="ndarray")
    i, j = sdm["i"].astype(np.int64), sdm["j"].astype(np.int64)
    d = nm.norm2(a[i] - b[j])  # as `_dense` computes it, not as cKDTree's compiled code
    keep = d <= radius[i]
    i, j, d = i[keep], j[keep], d[keep]
    order = np.lexsort((j, i))
    return i[order], j[order], d[order]


def boundary_poses(n: int, size: float,
                   rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """n entry poses at uniform points of the boundary, each heading for a uniform interior
    waypoint; returns (poses (n, 3), waypoints (n, 2))."""
    s = rng.uniform(0.0, 4.0 * size, size=n)
    side, u = np.divmod(s, size)
    x = np.select([side == 0, side == 1, side == 2], [u, size, size - u], 0.0)
    y = np.select([side == 0, side == 1, side == 2], [0.0, u, size], size - u)
    waypoints = rng.uniform(0.0, size, size=(n, 2))
    heading = nm.atan2(waypoints[:, 1] - y, waypoints[:, 0] - x)
    return np.stack([x, y, heading], axis=1), waypoints


def entry_poses(n: int, size: float, rng: np.random.Generator, swat_xy: np.ndarray,
                candidates: int) -> tuple[np.ndarray, np.ndarray]:
    """Like `boundary_poses`, but each target picks, among `candidates` uniform boundary
    points, the one farthest from every SWAT: an intruder enters where nobody guards."""
    if candidates <= 1 or len(swat_xy) == 0:
        return boundary_poses(n, size, rng)
    poses, wps = boundary_poses(n * candidates, size, rng)
    gap = _dense(poses[:, :2], swat_xy).min(axis=1).reshape(n, candidates)
    pick = np.argmax(gap, axis=1) + candidates * np.arange(n)
    return poses[pick], wps[pick]


def refresh_waypoints(pos: np.ndarray, waypoints: np.ndarray, size: float,
                      rng: np.random.Generator) -> np.ndarray:
    """Waypoints with those reached (within WAYPOINT_TOL) redrawn uniformly in the workspace."""
    reached = nm.hypot(*(waypoints - pos).T) < WAYPOINT_TOL
    out = waypoints.copy()
    if reached.any():
        out[reached] = rng.uniform(0.0, size, size=(int(reached.sum()), 2))
    return out


def repulsion(pos: np.ndarray, swats: Swats, threat: float, close: float) -> np.ndarray:
    """(T, 2) sum over the SWATs that threaten each target of k_flee (1 - d/r) (p - s)/d:
    those within `close` metres, and those within `threat` metres that chase it."""
    t, s, d = pairs_within(pos, swats.xy, np.full(len(pos), max(threat, close)))
    away = (pos[t] - swats.xy[s]) / np.maximum(d, 1e-9)[:, None]
    sin_h, cos_h = nm.sincos(swats.heading[s])
    facing = cos_h * away[:, 0] + sin_h * away[:, 1]
    chases = (d <= threat) & (swats.speed[s] > MOVING) & (facing >= CHASE_COS)
    keep = (d <= close) | chases
    t, d, away = t[keep], d[keep], away[keep]
    w = K_FLEE * np.clip(1.0 - d / max(threat, close), 0.0, None)
    rep = np.zeros_like(pos)
    np.add.at(rep, t, w[:, None] * away)
    return rep


def target_goals(pos: np.ndarray, waypoints: np.ndarray, swats: Swats, res_xy: np.ndarray,
                 sensing: float, size: float, threat: float,
                 close: float) -> tuple[np.ndarray, np.ndarray]:
    """Steering points (T, 2) for the targets, and their waypoints updated for fleeing.
    Resources are seen within `sensing` metres; threatening SWATs (`repulsion`) evaded.

    A target that flees while exploring moves its waypoint far along its flight, so that
    it does not turn back towards the SWAT once out of sight.
    """
    near, dist = nearest_within(res_xy, pos, sensing)
    sees_res = near >= 0
    res_goal = res_xy[np.maximum(near, 0)] if len(res_xy) else pos
    goal = np.where(sees_res[:, None], res_goal, waypoints)
    rep = repulsion(pos, swats, threat, close)
    threatened = nm.hypot(*rep.T) > 0.0
    if not threatened.any():
        return goal, waypoints
    u_res = np.where(sees_res[:, None], (res_goal - pos) / np.maximum(dist, 1e-9)[:, None], 0.0)
    h = u_res + rep
    h_unit = h / np.maximum(nm.hypot(*h.T), 1e-9)[:, None]
    flee_goal = np.clip(pos + FLEE_LOOKAHEAD * h_unit, 0.0, size)
    goal = np.where(threatened[:, None], flee_goal, goal)
    moved = threatened & ~sees_res
    waypoints = waypoints.copy()
    waypoints[moved] = np.clip(pos[moved] + 0.25 * size * h_unit[moved], 0.0, size)
    return goal, waypoints


def target_commands(pose: np.ndarray, goal: np.ndarray, speed: np.ndarray,
                    turn_rate: np.ndarray, dt: float) -> np.ndarray:
    """(T, 2) unicycle commands (v, omega) towards the steering points over dt seconds."""
    return goto(pose, goal, speed, turn_rate, dt=dt)


def senses(pos: np.ndarray, swats: Swats, res_xy: np.ndarray, sensing: float, threat: float,
           close: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per target, what it senses: the indices of the resources within `sensing` and of
    the SWATs within max(threat, close) metres (sorted). A hair of margin keeps a point at
    exactly the range in; `target_goals` on the target's own share decides as on the whole
    world, which it recomputes the same way (`decide`)."""
    reach = max(threat, close) + 1e-6
    ti, si, _ = pairs_within(pos, swats.xy, np.full(len(pos), reach))
    tr, ri, _ = pairs_within(pos, res_xy, np.full(len(pos), sensing + 1e-6))
    return [(ri[tr == k], si[ti == k]) for k in range(len(pos))]


def decide(pose: np.ndarray, waypoint: np.ndarray, swats: Swats, res_xy: np.ndarray,
           sensing: float, size: float, threat: float,
           close: float) -> tuple[np.ndarray, np.ndarray]:
    """One TARGET's steering point (2,) and waypoint (2,) from what it senses alone (its
    pose (3,), its waypoint, the SWATs and resources in its ranges): the rule of
    `target_goals`, which gives the same as for the whole team at once wherever the world
    takes its distances densely (up to BRUTE_PAIRS target-SWAT pairs: every shipped
    scenario)."""
    goal, wps = target_goals(np.asarray(pose, dtype=float)[None, :2],
                             np.asarray(waypoint, dtype=float)[None, :], swats,
                             np.asarray(res_xy, dtype=float).reshape(-1, 2), sensing, size,
                             threat, close)
    return goal[0], wps[0]
