"""Unicycle kinematics (paper section II.A) as plain functions over arrays.

State per robot: (x, y, heading) in metres and radians; input: (v, omega) in m/s and rad/s.
"""
from __future__ import annotations

import numpy as np

from swarm import numerics as nm


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi)."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def clip_commands(cmd: np.ndarray, vmax: np.ndarray, wmax: np.ndarray) -> np.ndarray:
    """(v, omega) clipped to 0 <= v <= vmax and |omega| <= wmax (unicycles drive forward)."""
    out = np.empty_like(cmd, dtype=float)
    out[:, 0] = np.clip(np.nan_to_num(cmd[:, 0]), 0.0, vmax)
    out[:, 1] = np.clip(np.nan_to_num(cmd[:, 1]), -wmax, wmax)
    return out


def unicycle_step(pose: np.ndarray, cmd: np.ndarray, dt: float, size: float) -> np.ndarray:
    """Integrate (N, 3) poses under (N, 2) commands for dt seconds; positions stay in [0, size]^2.

    Exact arc integration for constant (v, omega) over dt, so the result does not depend on
    how finely physics is sub-stepped for straight motion.
    """
    x, y, th = pose[:, 0], pose[:, 1], pose[:, 2]
    v, w = cmd[:, 0], cmd[:, 1]
    small = np.abs(w) < 1e-9
    w_safe = np.where(small, 1.0, w)
    th2 = th + w * dt
    s, c = nm.sincos(np.concatenate([th, th2]))  # one call for both headings
    s1, s2, c1, c2 = s[:len(th)], s[len(th):], c[:len(th)], c[len(th):]
    dx = np.where(small, v * dt * c1, v / w_safe * (s2 - s1))
    dy = np.where(small, v * dt * s1, -v / w_safe * (c2 - c1))
    out = np.empty_like(pose, dtype=float)
    out[:, 0] = np.clip(x + dx, 0.0, size)
    out[:, 1] = np.clip(y + dy, 0.0, size)
    out[:, 2] = wrap_angle(th2)
    return out


def goto(pose: np.ndarray, goal: np.ndarray, vmax: np.ndarray, wmax: np.ndarray,
         dt: float = 1.0, tol: float = 0.05) -> np.ndarray:
    """(v, omega) that drive each unicycle towards its goal point (N, 2); NaN goal = stop.

    Turns at up to wmax towards the goal and moves at vmax scaled by cos(heading error),
    slowing so as not to overshoot within one step dt.
    """
    d = goal - pose[:, :2]
    dist = nm.hypot(d[:, 0], d[:, 1])
    err = wrap_angle(nm.atan2(d[:, 1], d[:, 0]) - pose[:, 2])
    w = np.clip(err / dt, -wmax, wmax)
    v = np.minimum(vmax, dist / dt) * np.clip(nm.cos(err), 0.0, 1.0)
    stop = ~np.isfinite(dist) | (dist < tol)
    cmd = np.stack([np.where(stop, 0.0, v), np.where(stop, 0.0, np.nan_to_num(w))], axis=1)
    return cmd
