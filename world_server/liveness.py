"""Who is live, from the Zenoh liveliness tokens of a run: the defenders' agents, the TARGET
processes and the viewer bridges. A robot whose token goes is lost (logged, counted, its
body stops where it is); one whose token comes back has rejoined."""
from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

from swarm.protocol import keys
from swarm.protocol.codec import DropCounter
from swarm.protocol.messages import TARGET_TEAM

log = logging.getLogger("world_server")


@dataclass
class ServerStats:
    """What the clock saw: late answers by robot, agents lost, wall time per phase."""

    late: dict[int, int] = field(default_factory=dict)  # robot -> deadlines missed
    lost: list[int] = field(default_factory=list)  # robots whose token went, in order
    # robots whose token came back after they were lost, in order
    rejoined: list[int] = field(default_factory=list)
    # {"time": unix s, "step", "event": "lost" | "rejoined", "robot"}: when, for fault figures
    events: list[dict[str, Any]] = field(default_factory=list)
    joined_s: float = 0.0  # start until every expected agent was live
    live_at_start: int = 0
    steps_per_s: float = 0.0
    overruns: int = 0  # realtime: steps that started a period or more late (schedule restarted)
    control_drops: dict[str, int] = field(default_factory=dict)

    def count_late(self, robots: Iterable[int]) -> None:
        for r in robots:
            self.late[r] = self.late.get(r, 0) + 1


class Liveness:
    """The live members of a run. `team_of`: defender world id -> its team ("swat" or
    "scout"); `targets`: the world ids of the TARGET processes. A token of any other robot,
    or of a robot under another team's name, is dropped and counted."""

    def __init__(self, team_of: dict[int, str], targets: list[int], stats: ServerStats,
                 drops: DropCounter, step: Callable[[], int]) -> None:
        self.team_of = team_of
        self.targets = frozenset(targets)
        self.stats, self.drops, self._step = stats, drops, step
        self.live: set[int] = set()  # defenders
        self.targets_live: set[int] = set()
        self.viewers_live: set[int] = set()

    def update(self, key: str, alive: bool) -> None:
        """A liveliness token `key` appeared (`alive`) or went."""
        who = keys.alive_robot(key)
        if who is not None and who[0] == keys.VIEWER:
            (self.viewers_live.add if alive else self.viewers_live.discard)(who[1])
        elif who is not None and who[0] == TARGET_TEAM and who[1] in self.targets:
            self._track(who[1], alive, self.targets_live, "TARGET robot",
                        "it stops where it is")
        elif who is None or self.team_of.get(who[1]) != who[0]:
            self.drops.add("foreign_token")
        else:
            self._track(who[1], alive, self.live, "robot", "the team carries on without it")

    def _track(self, robot: int, alive: bool, members: set[int], what: str,
               then: str) -> None:
        step = self._step()
        if alive and robot not in members:
            members.add(robot)
            if robot in self.stats.lost:
                self._event("rejoined", robot, step)
                log.info("%s %d rejoined at step %d", what, robot, step)
            elif step:
                log.info("%s %d joined at step %d", what, robot, step)
        elif not alive and robot in members:
            members.discard(robot)
            self._event("lost", robot, step)
            log.warning("%s %d lost (its liveliness token went) at step %d; %s", what, robot,
                        step, then)

    def _event(self, event: str, robot: int, step: int) -> None:
        (self.stats.lost if event == "lost" else self.stats.rejoined).append(robot)
        self.stats.events.append({"time": time.time(), "step": step, "event": event,
                                  "robot": robot})


__all__ = ["Liveness", "ServerStats"]
