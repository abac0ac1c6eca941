"""swarm: K-serial stable coalitions (KS-COAL) for robot teams defending a territory.

The public API, for scripts and notebooks (examples/ shows each in use):

- problems: `load_problem`, `problem_from_json`, `save_problem`, `CoalitionProblem`,
  `TeamUtility`,
  `register_utility` (a utility kind of your own), `Utility`, `RobotTable`;
- algorithms: `solve` (every algorithm by name, `ALGORITHMS`), `SolveResult`, `is_kss`;
- episodes: `load_scenario`, `scenario_names`, `run_episode`, `snapshot_problem`,
  `Episode`, `InProcess`, `Coordinator`, `EpisodeResult`;
- transport: `MemoryNetwork`, `Radio`;
- errors: `SwarmError` (every error a user can cause), `ProblemError` (a bad problem
  file or utility spec; the message names the field).

Names are imported on first use, so `import swarm` stays light (an agent process, which
must not load the world's estimators, imports only what it uses).
"""
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

_EXPORTS = {
    "solve": "swarm.coalition.algorithms",
    "SolveResult": "swarm.coalition.result",
    "is_kss": "swarm.coalition.kss",
    "CoalitionProblem": "swarm.model.problem",
    "save_problem": "swarm.model.problem",
    "TeamUtility": "swarm.model.team",
    "Utility": "swarm.model.utility",
    "RobotTable": "swarm.model.utility",
    "register_utility": "swarm.model.utility",
    "load_problem": "swarm.tasks",
    "problem_from_json": "swarm.tasks",
    "ProblemError": "swarm.errors",
    "ScenarioCfg": "swarm.config",
    "load_scenario": "swarm.config",
    "scenario_names": "swarm.config",
    "Coordinator": "swarm.episode",
    "Episode": "swarm.episode",
    "EpisodeResult": "swarm.episode",
    "InProcess": "swarm.episode",
    "run_episode": "swarm.episode",
    "snapshot_problem": "swarm.episode",
    "MemoryNetwork": "swarm.transport.memory",
    "Radio": "swarm.transport.base",
    "SwarmError": "swarm.errors",
}

__all__ = [
    "ALGORITHMS",
    "CoalitionProblem",
    "Coordinator",
    "Episode",
    "EpisodeResult",
    "InProcess",
    "MemoryNetwork",
    "ProblemError",
    "Radio",
    "RobotTable",
    "ScenarioCfg",
    "SolveResult",
    "SwarmError",
    "TeamUtility",
    "Utility",
    "__version__",
    "is_kss",
    "load_problem",
    "load_scenario",
    "problem_from_json",
    "register_utility",
    "run_episode",
    "save_problem",
    "scenario_names",
    "snapshot_problem",
    "solve",
]


def __getattr__(name: str) -> Any:
    if name == "ALGORITHMS":  # the live list: plugins register after import
        from swarm.coalition.algorithms import names

        return names()
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'swarm' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__


if TYPE_CHECKING:
    from swarm.coalition.algorithms import solve

    ALGORITHMS: tuple[str, ...]
    from swarm.coalition.kss import is_kss
    from swarm.coalition.result import SolveResult
    from swarm.config import ScenarioCfg, load_scenario, scenario_names
    from swarm.episode import (
        Coordinator,
        Episode,
        EpisodeResult,
        InProcess,
        run_episode,
        snapshot_problem,
    )
    from swarm.errors import ProblemError, SwarmError
    from swarm.model.problem import CoalitionProblem, save_problem
    from swarm.model.team import TeamUtility
    from swarm.model.utility import RobotTable, Utility, register_utility
    from swarm.tasks import load_problem, problem_from_json
    from swarm.transport.base import Radio
    from swarm.transport.memory import MemoryNetwork
