"""An agent process stays light (docs/runtime.md: 170 of them share one machine's memory):
no torch, no rerun, no matplotlib."""
from __future__ import annotations

import subprocess
import sys


def test_the_agent_imports_no_heavy_library():
    code = ("import sys, agent.runtime; print(','.join(m for m in ('torch', 'rerun',"
            " 'matplotlib', 'torch_geometric') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True)
    assert out.stdout.strip() == ""
