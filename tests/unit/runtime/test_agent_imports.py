"""An agent process stays light (docs/runtime.md: 170 of them share one machine's memory and
start together): no torch, no rerun, no matplotlib, and no scipy until a motion or a large
team needs it (half a second of start-up)."""
from __future__ import annotations

import subprocess
import sys


def test_the_agent_imports_no_heavy_library():
    code = ("import sys, agent.runtime; print(','.join(m for m in ('torch', 'rerun',"
            " 'matplotlib', 'torch_geometric', 'scipy') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True)
    assert out.stdout.strip() == ""
