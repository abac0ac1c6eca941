"""`python -m agent` refuses a bad run id in one line, before it connects to anything."""
from __future__ import annotations

import subprocess
import sys


def test_a_bad_run_id_is_one_line_and_no_connection():
    out = subprocess.run([sys.executable, "-m", "agent", "--id", "0", "--run", "bad run",
                          "--connect", "tcp/127.0.0.1:9", "--timeout", "1"],
                         capture_output=True, text=True, timeout=60, check=False)
    assert out.returncode == 2
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "run id 'bad run'" in lines[0], out.stderr
    assert "router" not in lines[0]  # refused before trying to connect
