"""`python -m agent`'s body: one defender robot as a process (`agent.base`), run by its
clock's agent (`agent.lockstep` or `agent.realtime`, as the world server's `WorldInfo`
says).

No torch here (docs/runtime.md: memory); numpy runs single-threaded (`swarm up` sets the
thread variables; set them yourself when you start agents by hand).
"""
from __future__ import annotations

import logging
import os
import time
from typing import Any

from agent.base import Agent
from agent.link import robot_process, world_info
from agent.lockstep import LockstepAgent
from agent.realtime import RealtimeAgent
from agent.stats import write_stats
from swarm.errors import SwarmError
from swarm.protocol import keys
from swarm.protocol.codec import DropCounter
from swarm.transport.zenoh import client_session

log = logging.getLogger("agent")


def open_agent(robot: int, connect: list[str], run: str, timeout: float = 60.0) -> Agent:
    """Robot `robot`'s agent in run `run`, a client of `connect`: it asks the world server
    for the run (`WorldInfo`) and is the agent of the run's clock. SwarmError, in one
    line, if it cannot join (the session is closed then)."""
    try:  # a bad name is its own one-line error, before any connection
        keys.check_name(run, "run id")
    except ValueError as e:
        raise SwarmError(str(e)) from None
    session = client_session(connect)
    drops = DropCounter()
    try:
        info = world_info(session, run, timeout, drops)
    except BaseException:
        session.close()
        raise
    cls = RealtimeAgent if info.clock == "realtime" else LockstepAgent
    return cls(robot, session, info, timeout=timeout, drops=drops)


def single_threaded() -> None:
    """numpy's BLAS starts a thread pool per process unless told not to (docs/runtime.md);
    effective only before numpy is first imported, so `swarm up` sets it for its children."""
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")


def main_process(robot: int, connect: list[str], run: str, timeout: float = 60.0,
                 stats_dir: str | None = None, log_file: str | None = None) -> int:
    """The body of one agent process (`python -m agent` and `swarm up` both call it)."""
    profile = _profiler()

    def save(agent: Agent) -> None:
        if profile is not None:
            profile.disable()
            profile.dump_stats(os.path.join(os.environ["SWARM_PROFILE_DIR"],
                                            f"agent-{robot}.prof"))
        if stats_dir is not None:
            write_stats(agent.stats, stats_dir)

    return robot_process("agent", robot, lambda: open_agent(robot, connect, run, timeout),
                         save, stats_dir, log_file)


def _profiler() -> Any:
    """A running cProfile.Profile when SWARM_PROFILE_DIR names a directory (for finding
    where an agent's time goes: docs/runtime.md, "Measured"), else None."""
    if not os.environ.get("SWARM_PROFILE_DIR"):
        return None
    import cProfile

    # the main thread's CPU time: waiting is not work, and process_time would charge the
    # work of Zenoh's threads to whatever the main thread is blocked in
    prof = cProfile.Profile(time.thread_time)
    prof.enable()
    return prof
