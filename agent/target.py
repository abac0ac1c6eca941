"""One TARGET robot as a process: what it senses -> the intruders' rule -> its steering point.

A TARGET agent is a Zenoh client of its host's router, of the TARGET team. It reads only
its own team's keys (swarm.protocol.keys): what it senses each step
(`sense/target/<id>`, a `TargetSense`: its pose, its exploration waypoint, the resources
and SWATs within its ranges), plus the run's `world/info` and `end`. It never reads a
defender key. At each step it decides, from that alone, the paper's strategy
(swarm.world.targets: head for the nearest resource it sees, evade the SWATs that threaten
it, else explore towards its waypoint) and answers a `TargetCommand` (its steering point
and its waypoint) on `cmd/target/<id>`. Its controller tracks the steering point over the
step (the world's physics: the same plant as in `swarm sim`).

Its id is constant over the episode; the intruder it plays changes after a capture (the
robot re-enters at the border as a new intruder), which the world server says in each
`TargetSense`. Malformed messages are dropped and counted, never raised.
"""
from __future__ import annotations

import logging
import os
import queue
import sys
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agent.link import messages, robot_process, world_info
from swarm.config import ScenarioCfg, scenario_from_json
from swarm.errors import SwarmError
from swarm.files import write_json_atomic
from swarm.protocol import keys
from swarm.protocol.codec import DropCounter, encode
from swarm.protocol.messages import (
    TARGET_TEAM,
    EpisodeEnd,
    TargetCommand,
    TargetSense,
)
from swarm.transport.zenoh import client_session, declare_token, publisher, sync
from swarm.world import targets as tg
from swarm.world.sim import target_ranges

log = logging.getLogger("target")


@dataclass
class TargetStats:
    """What one TARGET agent counted (written as JSON with a stats dir)."""

    robot: int
    team: str = TARGET_TEAM
    pid: int = 0
    steps: int = 0
    intruders: list[int] = field(default_factory=list)  # the intruders it played, in order
    control_drops: int = 0
    bad_messages: int = 0
    decide_s: float = 0.0  # CPU of the decisions, summed
    keys_read: list[str] = field(default_factory=list)  # every key expression it reads


class TargetAgent:
    """TARGET robot `robot` of run `run`, a client of `connect`."""

    def __init__(self, robot: int, connect: list[str], run: str, *,
                 timeout: float = 60.0) -> None:
        self.robot, self.run, self.timeout = robot, keys.check_name(run, "run id"), timeout
        self.session = client_session(connect)
        self.drops = DropCounter()
        self._q: queue.Queue[bytes | None] = queue.Queue()
        self.info = world_info(self.session, self.run, timeout, self.drops)
        if robot not in self.info.target_ids:
            self.session.close()
            raise SwarmError(f"robot {robot} is not a TARGET of run {run!r}")
        self.cfg: ScenarioCfg = scenario_from_json(self.info.config)
        self.ranges = target_ranges(self.cfg)
        self.stats = TargetStats(robot, pid=os.getpid())
        reads = [keys.target_sense(run, robot), keys.episode_end(run)]
        self.stats.keys_read = [keys.world_info(run), *reads]
        self._subs = [self.session.declare_subscriber(k, self._arrive) for k in reads]
        self._cmd = publisher(self.session, keys.command(run, TARGET_TEAM, robot))
        sync(self.session)  # the router has our subscriptions before anyone sees us alive
        self._token = declare_token(self.session, keys.alive(run, TARGET_TEAM, robot))

    def _arrive(self, sample: Any) -> None:
        self._q.put(sample.payload.to_bytes())

    def run_forever(self) -> str:
        for msg in messages(self._q, self.timeout, self.drops, self.robot, log):
            if msg is None:
                self.stats.control_drops += 1
            elif isinstance(msg, EpisodeEnd):
                return msg.reason
            elif isinstance(msg, TargetSense) and msg.robot == self.robot:
                self._on_sense(msg)
            else:
                self.stats.bad_messages += 1
        return "timeout"

    def _on_sense(self, msg: TargetSense) -> None:
        c0 = time.thread_time()
        goal, waypoint = decide(msg, self.cfg.world.size, *self.ranges)
        self._cmd.put(encode(TargetCommand(step=msg.step, robot=self.robot,
                                           goal=(float(goal[0]), float(goal[1])),
                                           waypoint=(float(waypoint[0]), float(waypoint[1])))))
        self.stats.decide_s += time.thread_time() - c0
        self.stats.steps += 1
        if not self.stats.intruders or self.stats.intruders[-1] != msg.intruder:
            self.stats.intruders.append(msg.intruder)

    def close(self) -> None:
        if self.session.is_closed():
            return
        try:
            self._token.undeclare()
            for s in self._subs:
                s.undeclare()
        finally:
            self.session.close()


def decide(msg: TargetSense, size: float, sensing: float, threat: float,
           close: float) -> tuple[np.ndarray, np.ndarray]:
    """(steering point, waypoint) from one `TargetSense` (swarm.world.targets.decide)."""
    swat = np.array(msg.swat_pose, dtype=float).reshape(-1, 3)
    swats = tg.Swats(swat[:, :2], swat[:, 2], np.array(msg.swat_speed, dtype=float))
    return tg.decide(np.array(msg.pose, dtype=float), np.array(msg.waypoint, dtype=float),
                     swats, np.array(msg.resources, dtype=float).reshape(-1, 2), sensing,
                     size, threat, close)


def main_process(robot: int, connect: list[str], run: str, timeout: float = 60.0,
                 stats_dir: str | None = None, log_file: str | None = None) -> int:
    """The body of one TARGET process (`python -m agent --target` and `swarm up`)."""
    def save(agent: TargetAgent) -> None:
        if stats_dir is not None:
            write_json_atomic(os.path.join(stats_dir, f"target-{robot}.json"),
                              {**agent.stats.__dict__,
                               "heavy_modules": [m for m in ("torch", "rerun")
                                                 if m in sys.modules]})

    return robot_process("target", robot, lambda: TargetAgent(robot, connect, run,
                                                               timeout=timeout),
                         save, stats_dir, log_file)
