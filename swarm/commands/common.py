"""What the subcommands share: argument types and the end-of-episode line."""
from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from swarm.errors import SwarmError

if TYPE_CHECKING:  # the CLI must start fast: `swarm router` imports this module
    from swarm.episode import EpisodeResult


from swarm.argtypes import nonneg, positive  # noqa: F401 (the commands import them here)

MODEL_HELP = "the NAC family's model file (default: the one shipped in the package)"
POLICY_HELP = ("the RL policy file (`swarm rl train`; default: $SWARM_RL_POLICY, else the one "
               "shipped in the package)")


def use_policy(path: str | None) -> None:
    """--policy: every process of the run (this one, bench workers, agents) loads this RL
    policy (swarm.rl.algorithm.rl_plan reads $SWARM_RL_POLICY)."""
    if path is None:
        return
    from swarm.rl.algorithm import POLICY_ENV

    p = Path(path).resolve()
    if not p.is_file():
        raise SwarmError(f"no RL policy file {path}")
    os.environ[POLICY_ENV] = str(p)


def format_totals(d: dict[str, Any]) -> str:
    return (f"captures {d['captures']}  taken {d['taken']}  preserved {d['preserved']}  "
            f"score {d['score']}  utility {d['utility']:.2f}  messages {d['messages']}  "
            f"coordination {d['coord_wall_s']:.2f} s")


def print_episode(r: EpisodeResult) -> None:
    print(f"seed {r.seed}: " + format_totals(r.as_dict()) +
          f"  ({r.triggers} triggers, {r.converged} converged, {r.wall_s:.1f} s)")
