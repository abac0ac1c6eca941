"""`swarm up` refuses, before starting anything, a run this machine cannot hold."""
from __future__ import annotations

import subprocess
import sys
import time

import pytest

from swarm.commands import capacity
from swarm.commands.capacity import GIB, Machine
from swarm.errors import SwarmError


def test_the_estimate_grows_with_the_agents():
    small, large = capacity.estimate(120), capacity.estimate(70_000)
    assert small.memory < 4 * GIB  # what the default 170-robot run measured (2.4 GiB)
    assert large.memory > 1000 * GIB and large.processes == 70_000 + capacity.OTHER_PROCESSES
    assert large.threads > 70_000


def test_what_fits_passes_and_what_does_not_is_refused_in_one_line():
    roomy = Machine(memory=24 * GIB, threads=100_000)
    assert capacity.check(120, machine=roomy).agents == 120
    with pytest.raises(SwarmError) as e:
        capacity.check(70_000, machine=roomy)
    msg = str(e.value)
    assert "\n" not in msg
    assert "TiB of memory" in msg and "24.0 GiB is available" in msg and "--force" in msg
    assert "threads" in msg  # 70,000 agents need more than 100,000 threads too
    assert capacity.check(70_000, force=True, machine=roomy).agents == 70_000


def test_threads_alone_can_refuse_and_unknown_limits_do_not():
    few_threads = Machine(memory=1 << 50, threads=1_000)
    with pytest.raises(SwarmError, match="threads .* where the limit is 1,000"):
        capacity.check(120, machine=few_threads)
    assert capacity.check(10**6, machine=Machine(None, None)).agents == 10**6


def test_swarm_up_with_100000_robots_refuses_and_starts_nothing(tmp_path):
    run_dir = tmp_path / "run"
    t0 = time.monotonic()
    out = subprocess.run([sys.executable, "-m", "swarm", "up", "--robots", "100000",
                          "--run-dir", str(run_dir), "--viewer", "none"],
                         capture_output=True, text=True, timeout=120, check=False)
    assert out.returncode == 2
    err = out.stderr.strip().splitlines()
    assert len(err) == 1 and "nothing was started" in err[0] and "--force" in err[0], err
    assert not run_dir.exists()  # nothing written either
    assert time.monotonic() - t0 < 60
