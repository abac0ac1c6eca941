"""What a task kind is: one module (`explore.py`, `capture.py`, `defend.py`) defines its
utility and a `TaskKind` that says everything else the system needs of it; `swarm.tasks.
kinds.KINDS` lists them, the one place a kind is registered (docs/architecture.md,
"Adding a task kind").

The coalition problem of a step (`swarm.tasks.build.problem_from_view`), the motion
strategies (`swarm.tasks.motion`) and the viewer (`swarm.viz.scene`) read the kinds from
there; none of them names a kind. Metres, seconds.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from swarm import numerics as nm
from swarm.config import ScenarioCfg
from swarm.model.utility import RobotTable, Utility
from swarm.world.view import DefenderView

Point = tuple[float, float]


@dataclass(frozen=True)
class Places:
    """Where the viewer finds the tasks' places: the targets' true positions (id -> xy),
    the estimated clusters and the region centres of the team's view."""

    targets: Mapping[int, Sequence[float]]
    cluster_means: Sequence[Sequence[float]]
    region_centers: Sequence[Sequence[float]]


@dataclass(frozen=True)
class TaskKind:
    """One kind of task. Task `ref` of the kind (a region, a target, a cluster) has task id
    `id_base + ref`; `span` bounds the refs, so the id ranges of the kinds never overlap.

    - `refs(view)`: the refs of this step's tasks, in problem order;
    - `utilities(view, cfg, robots)`: their utilities, same order;
    - `capable(view, cfg)`: per defender of the view (those of `team`), the positions in
      `refs` of the tasks it can take;
    - `goals(view, ref, members, cfg, utility)`: (m, 2) goal points of the members (view
      indices) working on task `ref`, or None when the task is gone (they hold);
    - `place(ref, places)`: where the viewer links a robot on task `ref`, or None.
    """

    name: str
    team: str  # "scout" or "swat": the defenders that can take it
    id_base: int
    span: int
    refs: Callable[[DefenderView], list[int]]
    utilities: Callable[[DefenderView, ScenarioCfg, RobotTable], list[Utility]]
    capable: Callable[[DefenderView, ScenarioCfg], list[list[int]]]
    goals: Callable[[DefenderView, int, np.ndarray, ScenarioCfg, Utility | None],
                    np.ndarray | None]
    place: Callable[[int, Places], Point | None]
    limit: str = ""  # the error when a ref reaches `span` (naming the config key to change)

    def task_id(self, ref: int) -> int:
        return self.id_base + int(ref)


def nearest_ranked(src: np.ndarray, dst: np.ndarray, reach: float, most: int) -> list[list[int]]:
    """For each source point, the indices of at most `most` destination points within
    `reach` metres (inclusive), nearest first (ties by index)."""
    if len(dst) == 0 or most <= 0:
        return [[] for _ in range(len(src))]
    d = nm.norm2(src[:, None, :] - dst[None, :, :])
    order = np.argsort(d, axis=1, kind="stable")[:, :most]
    # nearest first, so those within reach are a prefix of each row (a NaN distance sorts
    # last and is never within reach): one count per row instead of a mask per row
    within = (np.take_along_axis(d, order, axis=1) <= reach).sum(axis=1)
    return [row[:n] for row, n in zip(order.tolist(), within.tolist())]


def in_list(ref: int, points: Sequence[Sequence[float]]) -> Point | None:
    """points[ref] as (x, y) when ref indexes `points`, else None."""
    if 0 <= ref < len(points):
        return (float(points[ref][0]), float(points[ref][1]))
    return None
