"""When the defenders coordinate, and with which seed: one rule for every runner (the
in-process episode, the world server, the agents), in a module light enough for an agent
process to import (no world)."""
from __future__ import annotations

import numpy as np

from swarm.config import ScenarioCfg


def is_trigger(step: int, cfg: ScenarioCfg, captured: bool) -> bool:
    """Coordination runs every `coordination.period` steps and at the step after a capture."""
    return step % cfg.coordination.period == 0 or captured


def trigger_seed(seed: int, step: int) -> int:
    """The seed of the coordination at `step` (Random-K's budgets, max-sum's ties)."""
    return int(np.random.SeedSequence([seed, step]).generate_state(1)[0])
