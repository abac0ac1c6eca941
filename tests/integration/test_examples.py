"""examples/: every script runs as a newcomer would run it (its own process, short flags)
and prints figures that make sense.

Each script runs in its own session (process group) under a hard timeout; the group is
killed at the end whatever happens. by_hand.py starts a real Zenoh router on a free
loopback port (multicast scouting off, as everywhere in the project), a world server and
one agent process per defender; listen.py listens to it, and the test checks that
by_hand.py leaves no process behind, also when interrupted.
"""
from __future__ import annotations

import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from swarm.config import load_scenario
from swarm.episode import run_episode
from tests.integration.procs import free_port, group_alive

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
# by_hand.py + listen.py: the default scenario scaled to 12 robots (7 SWAT + 1 SCOUT
# agents, 4 TARGET simulated); seed 6 has a capture within 12 steps
ROBOTS, STEPS, SEED = 12, 12, 6
ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
NUMBER = r"-?\d+(?:\.\d+)?"




def _kill_group(pgid: int) -> None:
    try:
        os.killpg(pgid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


@pytest.fixture(autouse=True)
def _ctrl_c_as_from_a_terminal(terminal_sigint: None) -> None:
    """Every test here may send Ctrl-C (conftest.terminal_sigint)."""


class Script:
    """One example in its own process group; stdout read line by line on a thread."""

    def __init__(self, name: str, *args: str) -> None:
        self.argv = [sys.executable, str(EXAMPLES / name), *args]
        self.proc = subprocess.Popen(self.argv, cwd=ROOT, env=ENV, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                     text=True, start_new_session=True)
        self.lines: list[str] = []
        self._q: queue.Queue[str | None] = queue.Queue()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self._q.put(line.rstrip("\n"))
        self._q.put(None)

    def wait_line(self, pattern: str, timeout: float) -> re.Match[str]:
        """The first line (from the next unread one on) that matches `pattern`."""
        end = time.monotonic() + timeout
        while (left := end - time.monotonic()) > 0:
            try:
                line = self._q.get(timeout=left)
            except queue.Empty:
                break
            if line is None:
                break
            self.lines.append(line)
            m = re.search(pattern, line)
            if m:
                return m
        raise AssertionError(f"no line matching {pattern!r} within {timeout} s:\n{self.text}")

    def finish(self, timeout: float) -> str:
        """Wait for the exit; the whole output."""
        try:
            self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            raise AssertionError(f"{self.argv[1]} still running after {timeout} s:\n"
                                 f"{self.text}") from None
        self._reader.join(timeout=10)
        while not self._q.empty():
            line = self._q.get_nowait()
            if line is not None:
                self.lines.append(line)
        return self.text

    @property
    def text(self) -> str:
        return "\n".join(self.lines)

    def kill(self) -> None:
        """Stop the script whatever state it is in. by_hand.py's children run in their own
        sessions, out of reach of a signal to its group: it gets SIGTERM first, to stop
        them itself, and then every group it said it started is killed too."""
        running = self.proc.poll() is None
        if running:
            try:
                os.killpg(self.proc.pid, signal.SIGTERM)
                self.proc.wait(timeout=15)
            except (ProcessLookupError, PermissionError, subprocess.TimeoutExpired):
                pass
        _kill_group(self.proc.pid)
        if self.proc.poll() is None:
            self.proc.wait(timeout=10)
        self._reader.join(timeout=5)
        while not self._q.empty():
            line = self._q.get_nowait()
            if line is not None:
                self.lines.append(line)
        for pid in child_pids(self.text) if running else []:
            _kill_group(pid)


@pytest.fixture
def scripts() -> Iterator[list[Script]]:
    started: list[Script] = []
    yield started
    for s in started:
        s.kill()


def run_example(scripts: list[Script], name: str, *args: str, timeout: float = 30.0) -> str:
    script = Script(name, *args)
    scripts.append(script)
    out = script.finish(timeout)
    assert script.proc.returncode == 0, f"{name} exited {script.proc.returncode}:\n{out}"
    return out


def rows(out: str, first: str) -> dict[str, list[str]]:
    """Table rows of `out` (first column matching `first`, then a number), by that column."""
    return {line.split()[0]: line.split()[1:] for line in out.splitlines()
            if re.match(rf"\s*(?:{first})\s+{NUMBER}\s", line)}


def child_pids(out: str) -> list[int]:
    return [int(p) for p in re.findall(r"^started \S+ \(pid (\d+)\)", out, re.MULTILINE)]


def assert_gone(pids: list[int], timeout: float = 10.0) -> None:
    end = time.monotonic() + timeout
    while any(group_alive(p) for p in pids) and time.monotonic() < end:
        time.sleep(0.1)
    left = [p for p in pids if group_alive(p)]
    for p in left:
        _kill_group(p)
    assert not left, f"process groups left running: {left}"


# ---------------------------------------------------------------- in-process examples

@pytest.mark.timeout(60)
def test_solve_problem_compares_algorithms_and_checks_ks2(scripts):
    out = run_example(scripts, "solve_problem.py", "-a", "ks2,greedy_ne,fast_max_sum,exact",
                      "-r", "50", "-s", "1")
    table = rows(out, "(ks2|greedy_ne|fast_max_sum|exact)")
    assert set(table) == {"ks2", "greedy_ne", "fast_max_sum", "exact"}, out
    utility = {a: float(r[0]) for a, r in table.items()}
    for algo, (u, messages, rounds, converged, *assignment) in table.items():
        assert 0.0 <= float(u) <= 1.0 and int(messages) >= 0 and int(rounds) >= 0
        assert converged in ("yes", "no")
        assert {a.split("->")[0] for a in assignment} == {"1", "2", "3"}, (algo, out)
    assert all(utility["exact"] >= u - 1e-9 for u in utility.values()), out
    assert table["exact"][1:3] == ["0", "0"]  # exact sends no messages
    assert "ks2 result is 2-serial stable: yes" in out
    gap = float(re.search(rf"optimum - ks2 utility: ({NUMBER})", out).group(1))
    assert gap == pytest.approx(utility["exact"] - utility["ks2"], abs=1e-4)


@pytest.mark.timeout(60)
def test_solve_problem_refuses_a_bad_file_with_the_field(scripts, tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "coalition-problem/1", "robots": [], "tasks": [{"id": 1}]}')
    script = Script("solve_problem.py", str(bad))
    scripts.append(script)
    out = script.finish(30)
    assert script.proc.returncode == 2
    assert "tasks[0].utility" in out and "missing" in out, out


@pytest.mark.timeout(60)
def test_custom_scenario_runs_the_requested_steps(scripts):
    out = run_example(scripts, "custom_scenario.py", "-n", "14", "-t", "7", "-s", "3",
                      "--seeds", "2")
    assert re.search(r"scenario 'small': \d+ SWAT \+ \d+ SCOUT defenders, \d+ TARGET", out), out
    table = rows(out, r"\d+")
    assert sorted(table) == ["3", "4"], out
    for steps, captures, taken, score, utility, triggers, messages, _ in table.values():
        assert int(steps) == 7
        assert int(score) == int(captures) - int(taken)
        assert float(utility) >= 0.0 and int(triggers) >= 1 and int(messages) >= 0
    # the script's episode is the library's: same scenario, algorithm, seed, steps
    cfg = load_scenario(str(EXAMPLES / "scenarios" / "small.toml")).scaled(14)
    want = run_episode(cfg, "ks2", 3, steps=7)
    assert float(table["3"][4]) == pytest.approx(want.utility, abs=1e-3)


@pytest.mark.timeout(60)
def test_custom_utility_kind_is_solved_and_written(scripts, tmp_path):
    problem = tmp_path / "best_skill.json"
    out = run_example(scripts, "custom_utility.py", "-n", "5", "-s", "2", "-o", str(problem))
    assert "kinds best_skill, size_table" in out, out
    table = rows(out, "(ks2|exact)")
    ks2, exact = float(table["ks2"][0]), float(table["exact"][0])
    assert 0.0 < ks2 <= exact + 1e-9 <= 1.0 + 1e-9, out
    assert len(table["ks2"][3:]) == 5  # one robot->task pair per robot
    assert re.search(r"ks2 reaches \d+\.\d% of the optimum", out)
    text = problem.read_text()
    assert '"best_skill"' in text and '"initial"' in text


# ---------------------------------------------------------------- processes and Zenoh

@pytest.mark.timeout(120)
def test_listen_prints_every_step_of_a_swarm_started_by_hand(scripts, tmp_path):
    port, run = free_port(), f"examples-{os.getpid()}"
    hand = Script("by_hand.py", "-n", str(ROBOTS), "-t", str(STEPS), "-s", str(SEED),
                  "-p", str(port), "-r", run, "--viewers", "1", "--timeout", "90",
                  "--log-dir", str(tmp_path))
    scripts.append(hand)
    # listen.py retries until the router is up; the world server waits for its token
    out = run_example(scripts, "listen.py", "-c", f"tcp/127.0.0.1:{port}", "-r", run,
                      "--viewer", "-t", "60", timeout=100)
    hand_out = hand.finish(60)
    assert hand.proc.returncode == 0, hand_out

    states = [tuple(map(float, m.groups())) for m in re.finditer(
        rf"^\s*(\d+)\s+({NUMBER})\s+(\d+)\s+(\d+)\s+(-?\d+)\s+({NUMBER})$", out, re.MULTILINE)]
    assert len(states) >= 1, out
    steps = [int(s[0]) for s in states]
    assert steps == list(range(STEPS)), out  # with --viewer no step is missed
    for _, _, captures, taken, score, _ in states:
        assert score == captures - taken
    assert f"episode ended at step {STEPS} (finished); {STEPS} states heard" in out

    # the listener's last figures are the world server's summary, and `swarm sim`'s
    m = re.search(r"episode: (\d+) steps, captures (\d+), taken (\d+), preserved \d+, "
                  r"score (-?\d+)", hand_out)
    assert m, hand_out
    assert [int(g) for g in m.groups()] == [STEPS, *map(int, states[-1][2:5])]
    want = run_episode(load_scenario("default").scaled(ROBOTS), "ks2", SEED, steps=STEPS)
    assert (want.captures, want.taken, want.score) == tuple(map(int, states[-1][2:5]))
    assert want.captures >= 1  # the seed was chosen for it: the score is not trivially 0
    pids = child_pids(hand_out)
    assert len(pids) == 2 + 8  # router, world server, 7 SWAT + 1 SCOUT agents
    assert_gone(pids)
    assert "episode finished" in (tmp_path / "world_server.log").read_text()
    assert all("episode ended (finished)" in (tmp_path / f"agent-{i}.log").read_text()
               for i in range(8))


@pytest.mark.timeout(60)
def test_listen_says_so_when_no_router_answers(scripts):
    script = Script("listen.py", "-c", f"tcp/127.0.0.1:{free_port()}", "-t", "1")
    scripts.append(script)
    out = script.finish(30)
    assert script.proc.returncode == 1
    assert out.strip().splitlines()[-1].startswith("error: cannot reach the Zenoh router"), out


@pytest.mark.timeout(60)
def test_by_hand_stops_every_process_on_ctrl_c(scripts, tmp_path):
    # --viewers 1 with no viewer: the world server waits before its first step
    hand = Script("by_hand.py", "-n", "6", "-t", "5", "--viewers", "1", "--log-dir",
                  str(tmp_path))
    scripts.append(hand)
    hand.wait_line(r"^waiting for the world server", timeout=30)
    pids = child_pids(hand.text)
    assert len(pids) >= 3  # router, world server, agents
    time.sleep(1.0)  # let the children get going
    os.killpg(hand.proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C sends
    out = hand.finish(30)
    assert hand.proc.returncode == 130, out
    assert "interrupted: stopping every process" in out
    assert_gone(pids)
