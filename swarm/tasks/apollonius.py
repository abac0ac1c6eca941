"""Pursuit geometry of a capture: Apollonius discs and the evader's safe region.

A pursuer at p with speed v_p and an evader at e with speed v_e < v_p reach a point x at
the same time on the Apollonius circle; the evader reaches x first exactly inside the disc

    centre = (e - lam^2 p) / (1 - lam^2),   radius = lam |p - e| / (1 - lam^2),   lam = v_e / v_p.

The evader's safe region is the intersection of its pursuers' discs with the workspace
[0, size]^2: convex, it contains e. Along escape direction u the evader leaves disc i at

    t_i(u) = lam^2 D^2 / (lam^2 c + sqrt(lam^4 c^2 + (1 - lam^2) lam^2 D^2)),   D = |p - e|,
    c = u . (p - e)

(the positive root of |t u|^2 = lam^2 |e + t u - p|^2 in its cancellation-free form), and
the workspace at t_ws(u). A pursuer not faster than the evader bounds nothing. The capture
utilities (`swarm.tasks.capture`) and the pursuers' motion are built on it. Metres, seconds.
"""
from __future__ import annotations

import functools
import itertools

import numpy as np

from swarm import numerics as nm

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


def apollonius_disc(p: np.ndarray, v_p: np.ndarray | float, e: np.ndarray,
                    v_e: float) -> tuple[np.ndarray, np.ndarray]:
    """(centres (..., 2), radii (...)) of the discs where the evader at e arrives before the
    pursuers at p (..., 2) with speeds v_p (...); needs v_e < v_p."""
    lam = v_e / np.asarray(v_p, dtype=float)
    k = 1.0 - lam * lam
    return (e - (lam * lam)[..., None] * p) / k[..., None], lam * nm.norm2(p - e) / k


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
    # a pursuer with no known state has an infinite position: its inf * 0 and inf - inf
    # give NaN here, and its row is inf at the end (`valid`)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        d2 = (w[:, 0] * w[:, 0] + w[:, 1] * w[:, 1])[:, None]
        c = w[:, :1] * dirs[None, :, 0] + w[:, 1:] * dirs[None, :, 1]  # (P, n)
        l2 = lam * lam
        root = np.sqrt(l2 * l2 * c * c + (1.0 - l2) * l2 * d2)
        t = np.where((d2 > 0.0) & (l2 > 0.0), l2 * d2 / (l2 * c + root), 0.0)
    valid = np.isfinite(lam) & np.all(np.isfinite(pos), axis=1)[:, None]
    return np.where(valid & np.isfinite(t), t, np.inf)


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
    centre, radius = apollonius_disc(pos[ok], v[ok], e, evader_speed)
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
    it can survive when the pursuers close in. Monotone non-increasing in the pursuers but
    not submodular (docs/tasks.md). `CaptureTime`, the default capture utility, computes
    the same time over sampled escape rays, each pursuer's disc taken from its capture
    front."""
    e = np.clip(np.asarray(evader, dtype=float), 0.0, size)
    far = safe_region_far_point(e, evader_speed, pos, speed, size)
    dist = float(nm.norm2(far - e))
    return dist / evader_speed if dist > 0.0 else 0.0
