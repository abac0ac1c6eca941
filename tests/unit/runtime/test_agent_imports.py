"""An agent process stays light (docs/runtime.md: 170 of them share one machine's memory and
start together): no torch, no rerun, no matplotlib, and no scipy until a large team needs
its k-d tree (0.7 s of CPU at start-up): planning a motion (`swarm.linear_assignment`) needs
none."""
from __future__ import annotations

import json
import subprocess
import sys

HEAVY = ("torch", "rerun", "matplotlib", "torch_geometric", "scipy")


def _heavy_loaded_after(code: str) -> list[str]:
    """The heavy libraries a fresh interpreter has loaded after running `code`."""
    probe = (f"{code}\nimport json, sys\n"
             f"print(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}} & {set(HEAVY)!r})))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         timeout=120, check=False)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_the_agent_imports_no_heavy_library():
    assert _heavy_loaded_after("import agent.runtime") == []


def test_planning_a_motion_imports_no_scipy():
    """The ring slots, the scouts' cells and the GMM's labels (the world server's) are
    assigned without scipy."""
    assert _heavy_loaded_after(
        "import numpy as np; import agent.runtime, agent.target\n"
        "from swarm.tasks.defend import ring_slots\n"
        "from swarm.tasks.explore import explore_goals\n"
        "from swarm.world.knowledge import _relabel\n"
        "ring_slots(np.array([5.0, 5.0]), 2.0, np.random.default_rng(0).random((4, 2)))\n"
        "explore_goals(np.zeros((2, 2)), np.ones((6, 2)), np.full(6, np.inf), 1.0, (0.0, 0.0))\n"
        "_relabel(np.eye(3)[:, :2], np.eye(3)[:2, :2])") == []
