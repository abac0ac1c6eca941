"""What every robot's process does the same way, defender or TARGET (light: no algorithm
code, so a TARGET agent does not import the coalition package)."""
from __future__ import annotations

import logging
import os
import queue
import time
from collections.abc import Iterator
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
             log: logging.Logger) -> Iterator[Message | None]:
    """The messages the world server sends this robot, decoded (None: one the codec
    dropped), until none came for `timeout` seconds (then it says so and stops). A None on
    the queue is a wake-up mark, not a message: skipped."""
    while True:
        try:
            data = inbox.get(timeout=timeout)
        except queue.Empty:
            log.warning("robot %d: nothing from the world server for %.0f s; leaving",
                        robot, timeout)
            return
        if data is not None:
            yield decode(data, drops)
