"""DefenderView <-> TeamView: the team's shared knowledge on the wire, exactly.

`to_wire` and `from_wire` round-trip every array bit for bit (float64 survives msgpack; ids
and counts come back as int64, flags as bool, empty arrays with their shapes), so an agent
that builds its coalition problem from a received view builds the very problem the world
server and `swarm sim` build (tests/unit/protocol/test_views.py).
"""
from __future__ import annotations

import math

import numpy as np

from swarm.model.problem import IDLE
from swarm.protocol.messages import TeamView, as_ints, as_points, as_poses
from swarm.world.view import DefenderView


def _floats(a: np.ndarray) -> tuple[float, ...]:
    return tuple(float(v) for v in np.asarray(a, dtype=float).ravel())


def _points(rows: tuple[tuple[float, float], ...]) -> np.ndarray:
    return np.array(rows, dtype=float).reshape(-1, 2)


def to_wire(view: DefenderView, tasks: np.ndarray, trigger: int) -> TeamView:
    """The TeamView of `view`; `tasks` (D,) the task id each defender executed the step
    before (-1 idle), `trigger` this step's coordination trigger index (-1: none)."""
    g = int(view.cell_age.shape[0])
    ages = tuple(None if not math.isfinite(a) else float(a) for a in view.cell_age.ravel())
    return TeamView(
        step=int(view.step), time=float(view.time), trigger=int(trigger), size=float(view.size),
        ids=as_ints(view.ids), is_scout=tuple(bool(b) for b in view.is_scout),
        pose=as_poses(view.pose), speed=_floats(view.speed), tasks=as_ints(tasks),
        target_ids=as_ints(view.target_ids), target_pos=as_points(view.target_pos),
        target_speed=float(view.target_speed), region_centers=as_points(view.region_centers),
        region_half=float(view.region_half),
        region_uncertainty=_floats(view.region_uncertainty), grid=g, cell_age=ages,
        cell=float(view.cell), resources=as_points(view.resources),
        cluster_means=as_points(view.cluster_means), cluster_std=_floats(view.cluster_std),
        cluster_weight=_floats(view.cluster_weight),
        cluster_count=as_ints(view.cluster_count))


def published(view: DefenderView, previous: dict[int, int], trigger: int) -> TeamView:
    """The TeamView the world server publishes at a step: `previous` (robot id -> task id,
    what `tasks_of` gives back) the tasks executed the step before, idle for the rest."""
    tasks = np.array([previous.get(int(i), IDLE) for i in view.ids], dtype=np.int64)
    return to_wire(view, tasks, trigger)


def from_wire(msg: TeamView) -> DefenderView:
    """The DefenderView a TeamView carries (never-seen cells come back as inf)."""
    ages = np.array([np.inf if a is None else a for a in msg.cell_age],
                    dtype=float).reshape(msg.grid, msg.grid)
    return DefenderView(
        step=msg.step, time=msg.time, size=msg.size,
        ids=np.array(msg.ids, dtype=np.int64), is_scout=np.array(msg.is_scout, dtype=bool),
        pose=np.array(msg.pose, dtype=float).reshape(-1, 3),
        speed=np.array(msg.speed, dtype=float),
        target_ids=np.array(msg.target_ids, dtype=np.int64),
        target_pos=_points(msg.target_pos), target_speed=msg.target_speed,
        region_centers=_points(msg.region_centers), region_half=msg.region_half,
        region_uncertainty=np.array(msg.region_uncertainty, dtype=float), cell_age=ages,
        cell=msg.cell, resources=_points(msg.resources),
        cluster_means=_points(msg.cluster_means),
        cluster_std=np.array(msg.cluster_std, dtype=float),
        cluster_weight=np.array(msg.cluster_weight, dtype=float),
        cluster_count=np.array(msg.cluster_count, dtype=np.int64))


def tasks_of(msg: TeamView) -> dict[int, int]:
    """robot id -> task id executed at the step before (the `previous` of the problem)."""
    return dict(zip(msg.ids, msg.tasks))
