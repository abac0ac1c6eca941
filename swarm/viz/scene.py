"""What the viewer draws at one step, as plain arrays (no rerun here, so it is testable).

From the world server's `WorldState` (true poses, resources, score, each defender's task)
and the team's `TeamView` (the estimated GMM, region centres): robots by team with their
headings and sensing ranges, each defender linked, in its task's colour, to the task's
place (capture: the target; defend: the estimated cluster; explore: the region centre),
targets, resources and the estimated mixture as 2-sigma rings. Metres.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from swarm.protocol.messages import TeamView, WorldState
from swarm.tasks.kinds import kind_of
from swarm.tasks.task_kind import Places

HEADING = 2.0  # length of a heading tick, metres
RING_POINTS = 13


@dataclass
class Scene:
    step: int
    teams: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]  # name -> (xy, heading, ids)
    tasks: dict[int, int]  # defender id -> task id
    links: list[np.ndarray]  # (2, 2) robot -> task place
    link_tasks: list[int]
    resources: np.ndarray  # (Q, 2)
    rings: list[np.ndarray]  # (RING_POINTS, 2) per estimated cluster
    scalars: dict[str, float]


def task_colour(task: int) -> tuple[int, int, int]:
    """A stable colour per task id (grey when idle)."""
    if task < 0:
        return (150, 150, 150)
    h = (task * 0.61803398875) % 1.0
    r, g, b = (np.clip(np.abs((h * 6 + o) % 6 - 3) - 1, 0, 1) for o in (0, 4, 2))
    return (int(60 + 195 * r), int(60 + 195 * g), int(60 + 195 * b))


def _ring(center: tuple[float, float], radius: float) -> np.ndarray:
    a = np.linspace(0.0, 2.0 * np.pi, RING_POINTS)
    return np.stack([center[0] + radius * np.cos(a), center[1] + radius * np.sin(a)], axis=1)


def _poses(rows: tuple[tuple[float, float, float], ...]) -> tuple[np.ndarray, np.ndarray]:
    a = np.array(rows, dtype=float).reshape(-1, 3)
    return a[:, :2], a[:, 2]


def scene(state: WorldState, view: TeamView | None) -> Scene:
    teams = {}
    for name, ids, poses in (("swat", state.swat_ids, state.swat_pose),
                             ("scout", state.scout_ids, state.scout_pose),
                             ("target", state.target_ids, state.target_pose)):
        xy, th = _poses(poses)
        teams[name] = (xy, th, np.array(ids, dtype=np.int64))
    tasks = dict(zip(state.defender_ids, state.defender_task))
    where = {int(i): xy for name in ("swat", "scout")
             for i, xy in zip(teams[name][2].tolist(), teams[name][0])}
    targets = dict(zip(state.target_ids, (p[:2] for p in state.target_pose)))
    links, link_tasks = [], []
    for robot, task in tasks.items():
        place = _place(task, targets, view)
        if place is not None and robot in where:
            links.append(np.array([where[robot], place], dtype=float))
            link_tasks.append(task)
    rings = []
    if view is not None:
        rings = [_ring(c, 2.0 * s) for c, s in zip(view.cluster_means, view.cluster_std)]
    return Scene(state.step, teams, tasks, links, link_tasks,
                 np.array(state.resource_pos, dtype=float).reshape(-1, 2), rings,
                 {"captures": float(state.captures), "taken": float(state.taken),
                  "score": float(state.score), "utility": float(state.utility),
                  "resources": float(state.preserved)})


def _place(task: int, targets: Mapping[int, tuple[float, ...]],
           view: TeamView | None) -> tuple[float, float] | None:
    """Where a robot on `task` is linked to: its kind says (`TaskKind.place`)."""
    if task < 0:
        return None
    kind = kind_of(task)
    places = Places(targets, view.cluster_means if view is not None else (),
                    view.region_centers if view is not None else ())
    return kind.place(task - kind.id_base, places)


def outlines(xy: np.ndarray, radius: float) -> list[np.ndarray]:
    """(RING_POINTS, 2) circles of `radius` around each point (the sensing ranges)."""
    if radius <= 0.0:
        return []
    return [_ring((float(x), float(y)), radius) for x, y in np.asarray(xy).reshape(-1, 2)]


def region_lines(size: float, regions: int) -> list[np.ndarray]:
    """(2, 2) segments between the `regions` x `regions` exploration regions."""
    cuts = [size * k / regions for k in range(1, regions)]
    return ([np.array([[c, 0.0], [c, size]]) for c in cuts]
            + [np.array([[0.0, c], [size, c]]) for c in cuts])


def headings(xy: np.ndarray, th: np.ndarray) -> list[np.ndarray]:
    tip = xy + HEADING * np.stack([np.cos(th), np.sin(th)], axis=1)
    return [np.array([a, b]) for a, b in zip(xy, tip)]
