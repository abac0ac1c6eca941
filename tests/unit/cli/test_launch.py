"""swarm.launch: a robot process started through `call_niced` runs at the niceness asked
(swarm up starts them so when a live viewer is attached)."""
from __future__ import annotations

import multiprocessing
import os

import pytest

from swarm.launch import call, call_niced


def test_a_niced_child_runs_at_lower_priority():
    ctx = multiprocessing.get_context("forkserver")
    before = os.nice(0)
    out = ctx.Queue()
    p = ctx.Process(target=call_niced, args=(7, call, "tests.unit.cli.test_launch",
                                             "_report", out))
    p.start()
    try:
        assert out.get(timeout=30) == min(before + 7, 19)
    finally:
        p.join(timeout=30)
        if p.is_alive():
            p.kill()
            p.join()
    assert p.exitcode == 0
    assert os.nice(0) == before  # the parent is untouched


def _report(out) -> None:
    out.put(os.nice(0))


@pytest.mark.parametrize(("given", "clock", "viewer", "want"), [
    (None, "realtime", "none", 10), (None, "lockstep", "spawn", 10),
    (None, "lockstep", "web", 10), (None, "lockstep", "none", 0),
    (0, "realtime", "spawn", 0), (3, "lockstep", "none", 3)])
def test_defenders_yield_to_the_world_where_a_clock_or_a_viewer_needs_it(given, clock, viewer,
                                                                         want):
    from swarm.commands.up_cmd import defender_niceness

    assert defender_niceness(given, clock, viewer) == want
