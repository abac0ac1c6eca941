"""The scenario tasks (docs/tasks.md): utility kinds `explore`, `capture`, `defend`.

Importing this package registers the three utility kinds with `swarm.model.utility`, so
problem files that use them load (`load_problem` here, or `swarm.load_problem`). Each kind
is one module with a `TaskKind` (`swarm.tasks.task_kind`), listed in `swarm.tasks.kinds.KINDS`.
The coalition problem of a simulation step is built by `swarm.tasks.build.problem_from_view`,
and the robots' goal points by `swarm.tasks.motion.motion_goals`.
"""
from __future__ import annotations

from swarm.model.problem import load_problem, problem_from_json
from swarm.tasks.apollonius import capture_time_estimate, safe_region_far_point
from swarm.tasks.capture import Capture
from swarm.tasks.defend import Defend, ring_radius
from swarm.tasks.explore import Explore

__all__ = ["Capture", "Defend", "Explore", "capture_time_estimate", "load_problem",
           "problem_from_json", "ring_radius", "safe_region_far_point"]
