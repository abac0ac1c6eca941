"""Motion strategies: a goal point per defender, from the kind of its task (docs/tasks.md).

Each kind's strategy lives in its module (`TaskKind.goals`):
- explore: the scouts of a region go to distinct cells among its oldest (Hungarian
  assignment by distance);
- capture: parallel pursuit (Petrosjan's Pi-strategy) on the Apollonius circles: each
  pursuer heads for the point of its own Apollonius circle on the evader's best escape
  line, the ray to the farthest point of the evader's safe region;
- defend: slots evenly spaced on the ring around the estimated cluster (Hungarian
  assignment);
- idle (or a task that is gone): NaN, hold position.

The agent turns goals into (v, omega) with `swarm.world.kinematics.goto`. Metres, seconds.
"""
from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from swarm.config import ScenarioCfg
from swarm.model.problem import IDLE, CoalitionProblem
from swarm.tasks.kinds import kind_of
from swarm.world.view import DefenderView


def _defender_tasks(ids: list[int], where: dict[int, int],
                    assign: list[int]) -> Iterator[tuple[int, int]]:
    """(view index, task index) of each defender in the problem with a task, view order."""
    for d, rid in enumerate(ids):
        i = where.get(int(rid))
        if i is not None and assign[i] != IDLE:
            yield d, assign[i]


def _groups(view: DefenderView, problem: CoalitionProblem,
            assignment: np.ndarray) -> dict[int, list[int]]:
    """Task id -> view indices of its members (view order), for defenders in the problem."""
    out: dict[int, list[int]] = {}
    for d, j in _defender_tasks(view.ids.tolist(), problem.robot_by_id,
                                np.asarray(assignment).tolist()):
        out.setdefault(problem.tasks[j].id, []).append(d)
    return out


def _task_goals(view: DefenderView, problem: CoalitionProblem, task_id: int,
                members: np.ndarray, cfg: ScenarioCfg) -> np.ndarray | None:
    kind = kind_of(task_id)
    util = next((t.utility for t in problem.tasks if t.id == task_id), None)
    return kind.goals(view, task_id - kind.id_base, members, cfg, util)


def motion_goals(view: DefenderView, problem: CoalitionProblem, assignment: np.ndarray,
                 cfg: ScenarioCfg) -> np.ndarray:
    """(D, 2) goal point of each defender (view order), NaN = hold: idle, not in the
    problem, or its task is gone. `assignment` is over the problem's robot indices."""
    goals = np.full((view.n_defenders, 2), np.nan)
    for task_id, members in _groups(view, problem, np.asarray(assignment)).items():
        idx = np.asarray(members, dtype=np.int64)
        g = _task_goals(view, problem, task_id, idx, cfg)
        if g is not None:
            goals[idx] = g
    return goals


def motion_goal(view: DefenderView, problem: CoalitionProblem, assignment: np.ndarray,
                cfg: ScenarioCfg, robot: int) -> np.ndarray:
    """The (2,) goal of one defender (world id `robot`), NaN = hold: what one agent computes.

    Only the robot's own coalition is evaluated, with the same members in the same order
    as `motion_goals`, so the goal equals that row of `motion_goals` bit for bit."""
    where = problem.robot_by_id
    ids = view.ids.tolist()
    i = where.get(int(robot))
    if i is None or int(robot) not in ids:
        return np.full(2, np.nan)
    assign = np.asarray(assignment).tolist()
    task = assign[i]
    if task == IDLE:
        return np.full(2, np.nan)
    members = [d for d, j in _defender_tasks(ids, where, assign) if j == task]  # as `_groups`
    g = _task_goals(view, problem, problem.tasks[task].id,
                    np.asarray(members, dtype=np.int64), cfg)
    return np.full(2, np.nan) if g is None else g[members.index(ids.index(int(robot)))]
