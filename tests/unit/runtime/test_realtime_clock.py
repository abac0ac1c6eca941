"""The realtime clock keeps the world's time: steps are due one period apart whatever the
server's own work between them, a server that stalled a whole period starts the schedule
again (counted), and a defender without a command of the step when the period ends is
counted late and keeps its last command for one period."""
from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from world_server import clocks
from world_server.clocks import RealtimeClock
from world_server.liveness import ServerStats

DT = 1.0


class Host:
    """What the realtime clock uses of a world server: the defenders, who is live, the
    commands that came before a time, the late counts."""

    def __init__(self, answering: set[int]) -> None:
        self.cfg = SimpleNamespace(world=SimpleNamespace(dt=DT))
        self.ids = np.array([0, 1, 2])
        self.live = {0, 1, 2}
        self.stats = ServerStats()
        self.answering = answering
        self.behind: set[int] = set()  # robots whose command is of the step before
        self.until: list[float] = []  # the end of each step's window

    def commands_until(self, step: int, members: set[int], end: float,
                       stale: int = 0) -> dict[int, Any]:
        self.until.append(end)
        of = {r: step - (r in self.behind) for r in members & self.answering}
        return {r: SimpleNamespace(step=s, robot=r, v=1.0 + s, omega=0.0, task=-1)
                for r, s in of.items() if s >= step - stale}


class Clock:
    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.now = 100.0
        monkeypatch.setattr(clocks.time, "monotonic", lambda: self.now)


def problem(n: int = 3) -> Any:
    return SimpleNamespace(robots=[SimpleNamespace(id=i) for i in range(n)],
                           executable=lambda i, task: task)


def step(clock: RealtimeClock, k: int) -> np.ndarray:
    """The step's command array (robot -> v, omega)."""
    clock.live(k)
    view = SimpleNamespace(ids=np.array([0, 1, 2]))
    return clock.act(k, view, problem(), np.full(3, -1))[0]


@pytest.mark.parametrize("work", [0.0, 0.05, 0.3, 0.9])
def test_steps_are_due_one_period_apart_whatever_the_servers_own_work(monkeypatch, work):
    t = Clock(monkeypatch)
    host = Host({0, 1, 2})
    clock = RealtimeClock(host)
    for k in range(6):
        step(clock, k)
        t.now = host.until[-1] + work  # the window ends, then physics, view and state
    assert host.until == pytest.approx([100.0 + DT * (k + 1) for k in range(6)])
    assert host.stats.overruns == 0 and host.stats.late == {}


def test_a_server_a_period_behind_starts_the_schedule_again_and_says_so(monkeypatch):
    t = Clock(monkeypatch)
    host = Host({0, 1, 2})
    clock = RealtimeClock(host)
    step(clock, 0)  # window until 101
    t.now = 101.2
    step(clock, 1)  # due at 101: a little late, its window still ends at 102
    t.now = 104.5  # the server stalled: step 2 was due at 102
    step(clock, 2)
    t.now = 105.6
    step(clock, 3)
    assert host.until == pytest.approx([101.0, 102.0, 105.5, 106.5])
    assert host.stats.overruns == 1


def test_a_defender_without_a_command_in_its_period_is_late(monkeypatch):
    Clock(monkeypatch)
    host = Host({0, 2})
    clock = RealtimeClock(host)
    step(clock, 0)
    host.live = {0, 2}  # robot 1 lost: not late, gone
    step(clock, 1)
    assert host.stats.late == {1: 1}


def test_a_late_robot_moves_by_its_last_command_for_one_period_then_stands(monkeypatch):
    Clock(monkeypatch)
    host = Host({0, 1, 2})
    clock = RealtimeClock(host)
    assert step(clock, 0)[:, 0].tolist() == [1.0, 1.0, 1.0]
    host.behind = {1}  # robot 1's command of step 0 comes in step 1's window
    assert step(clock, 1)[:, 0].tolist() == [2.0, 1.0, 2.0]
    host.behind, host.answering = set(), {0, 2}  # then nothing from robot 1
    # its newest is step 0's, two periods old: it stands
    assert step(clock, 2)[:, 0].tolist() == [3.0, 0.0, 3.0]
    host.answering = {0, 1, 2}
    assert step(clock, 3)[:, 0].tolist() == [4.0, 4.0, 4.0]
    assert host.stats.late == {1: 2}
