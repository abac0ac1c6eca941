"""`WorldServer.wait_for`, the lockstep clock's wait for the robots' answers: what came
in time counts even when the server itself looks late, and nothing holds a step past its
deadline."""
from __future__ import annotations

import queue
import time
from types import SimpleNamespace
from typing import Any

from swarm.protocol.messages import VelocityCommand
from world_server.liveness import ServerStats
from world_server.server import WorldServer


class Host:
    """What `wait_for` uses of a world server: its message queue, the live robots, the
    deadline and the late counts."""

    def __init__(self, queued: list[Any], deadline: float, flood: bool = False) -> None:
        self._q: queue.Queue[Any] = queue.Queue()
        for m in queued:
            self._q.put(m)
        self.flood = flood
        self.live = {0, 1, 2}
        self.deadline = deadline
        self.stats = ServerStats()
        self.world = SimpleNamespace(step_count=7)

    def _pump(self, timeout: float) -> Any:
        if self.flood:  # every look finds one more junk message behind it
            self._q.put("junk")
        try:
            return self._q.get(timeout=max(timeout, 0.0))
        except queue.Empty:
            return None


def answer(m: Any) -> int | None:
    return m[0] if isinstance(m, tuple) and m[1] == "done" else None


def test_answers_queued_before_a_late_look_count_and_nobody_is_late():
    """A server that looks only after its deadline (it was starved on a loaded machine)
    takes the answers already waiting in its queue before it calls anyone late."""
    host = Host([(0, "done"), "junk", (2, "done"), (1, "done")], deadline=0.0)
    got = WorldServer.wait_for(host, {0, 1, 2}, answer, "command")  # type: ignore[arg-type]
    assert set(got) == {0, 1, 2} and host.stats.late == {}


def test_a_robot_that_did_not_answer_is_late_and_the_others_count(caplog):
    host = Host([(0, "done"), (2, "done"), (5, "done")], deadline=0.0)  # 5: not wanted
    got = WorldServer.wait_for(host, {0, 1, 2}, answer, "command")  # type: ignore[arg-type]
    assert set(got) == {0, 2} and host.stats.late == {1: 1}
    assert "step 7: no command from robots [1] within 0.0 s" in caplog.text


def test_a_flood_of_junk_does_not_hold_the_step_past_its_deadline():
    host = Host([], deadline=0.2, flood=True)
    t0 = time.monotonic()
    got = WorldServer.wait_for(host, {0, 1, 2}, answer, "command")  # type: ignore[arg-type]
    assert got == {} and host.stats.late == {0: 1, 1: 1, 2: 1}
    assert time.monotonic() - t0 < 5.0


def test_realtime_commands_take_the_newest_of_the_step_or_the_one_before():
    """`commands_until` with `stale=1` (the realtime clock): a robot's command of this step
    wins over its command of the step before, whatever came first; a command of the step
    before counts for a robot with none of this step; older ones and other robots' do not."""
    def cmd(step: int, robot: int) -> VelocityCommand:
        return VelocityCommand(step=step, robot=robot, v=float(step), omega=0.0, task=-1)

    queued = [cmd(5, 0), cmd(4, 0), cmd(4, 1), cmd(3, 2), cmd(5, 9), "junk", cmd(4, 3),
              cmd(5, 3)]
    host = Host(queued, deadline=0.0)
    got = WorldServer.commands_until(host, 5, {0, 1, 2, 3},  # type: ignore[arg-type]
                                     time.monotonic() + 0.3, stale=1)
    assert {r: c.step for r, c in got.items()} == {0: 5, 1: 4, 3: 5}
    host = Host(queued, deadline=0.0)
    got = WorldServer.commands_until(host, 5, {0, 1, 2, 3},  # type: ignore[arg-type]
                                     time.monotonic() + 0.3)
    assert {r: c.step for r, c in got.items()} == {0: 5, 3: 5}
