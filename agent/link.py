"""What every robot's process does the same way, defender or TARGET (light: no algorithm
code, so a TARGET agent does not import the coalition package)."""
from __future__ import annotations

import logging
import os
import queue
import time
from collections.abc import Callable, Iterator
from typing import Any

from swarm.errors import SwarmError
from swarm.protocol import keys
from swarm.protocol.codec import DropCounter, decode
from swarm.protocol.messages import Message, WorldInfo
from swarm.transport.zenoh import fetch


def world_info(session: Any, run: str, timeout: float, drops: DropCounter) -> WorldInfo:
    """The run's WorldInfo from the world server's queryable, asked every 0.2 s; on no
    answer within `timeout` seconds the session is closed and SwarmError (one line)."""
    deadline = time.monotonic() + timeout
    while True:
        data = fetch(session, keys.world_info(run), timeout=1.0)
        info = None if data is None else decode(data, drops)
        if isinstance(info, WorldInfo):
            return info
        if time.monotonic() > deadline:
            session.close()
            raise SwarmError(f"no world server answered for run {run!r} within "
                             f"{timeout:.0f} s (is `python -m world_server` running?)")
        time.sleep(0.2)


def log_to(log_file: str | None) -> None:
    """Send this process's stderr (its log) to `log_file`, appended; None leaves it."""
    if log_file is not None:
        fd = os.open(log_file, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        os.dup2(fd, 2)
        os.close(fd)


def messages(inbox: queue.Queue[bytes | None], timeout: float, drops: DropCounter, robot: int,
             log: logging.Logger, spent: Callable[[float], None] | None = None
             ) -> Iterator[Message | None]:
    """The messages the world server sends this robot, decoded (None: one the codec
    dropped), until none came for `timeout` seconds (then it says so and stops). A None on
    the queue is a wake-up mark, not a message: skipped. `spent`, if given, is told the
    thread CPU seconds of each decode."""
    while True:
        try:
            data = inbox.get(timeout=timeout)
        except queue.Empty:
            log.warning("robot %d: nothing from the world server for %.0f s; leaving",
                        robot, timeout)
            return
        if data is None:
            continue
        if spent is None:
            yield decode(data, drops)
            continue
        c0 = time.thread_time()
        msg = decode(data, drops)
        spent(time.thread_time() - c0)
        yield msg


def robot_process(kind: str, robot: int, open_robot: Callable[[], Any],
                  save: Callable[[Any], None] | None, stats_dir: str | None,
                  log_file: str | None) -> int:
    """The body of one robot's process, `kind` "agent" or "target": its log, the robot
    opened (`open_robot`; exit 2 on a SwarmError), its pid file in `stats_dir`, its run,
    then `save(robot)` whatever ended it. Exit 0 when the episode finished or it was
    interrupted, 1 otherwise."""
    from swarm.launch import settle_gc

    log_to(log_file)
    logging.basicConfig(level=logging.INFO, format=f"{kind} {robot}: %(message)s", force=True)
    log = logging.getLogger("agent")
    try:
        agent = open_robot()
    except SwarmError as e:
        log.error("%s", e)
        return 2
    if stats_dir is not None:  # who is who, for operators (and tests) that signal one robot
        with open(os.path.join(stats_dir, f"{kind}-{robot}.pid"), "w") as f:
            f.write(f"{os.getpid()}\n")
    settle_gc()
    try:
        reason = agent.run_forever()
        log.info("episode ended (%s) after %d steps", reason, agent.stats.steps)
    except KeyboardInterrupt:
        reason = "interrupted"
    finally:
        agent.close()
        if save is not None:
            save(agent)
    return 0 if reason in ("finished", "interrupted") else 1

