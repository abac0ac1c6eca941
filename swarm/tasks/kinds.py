"""The task kinds of the world, in problem order: the one place a kind is registered.

To add a kind, write its module (a utility registered with
`swarm.model.utility.register_utility`, and a `TaskKind`) and list its `KIND` here; the
problem builder, the motion strategies and the viewer pick it up (docs/architecture.md,
"Adding a task kind").
"""
from __future__ import annotations

from swarm.tasks import capture, defend, explore
from swarm.tasks.task_kind import TaskKind

KINDS: tuple[TaskKind, ...] = (explore.KIND, capture.KIND, defend.KIND)
BY_NAME = {k.name: k for k in KINDS}


def task_id(kind: str, ref: int) -> int:
    """The task id of task `ref` (region, target, cluster) of the kind named `kind`."""
    return BY_NAME[kind].task_id(ref)


def kind_of(task_id: int) -> TaskKind:
    """The kind whose id range holds `task_id` (>= 0)."""
    for k in sorted(KINDS, key=lambda k: -k.id_base):
        if task_id >= k.id_base:
            return k
    raise ValueError(f"task id {task_id} belongs to no kind")


def task_ref(task_id: int) -> tuple[str, int]:
    """(kind name, region / cluster / target id) named by a task id."""
    k = kind_of(task_id)
    return k.name, task_id - k.id_base
