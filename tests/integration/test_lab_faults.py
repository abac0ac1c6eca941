"""Faults on a lab of 3 hosts (network namespaces, needs root): a partition, a router killed
and restarted, an agent frozen, the world server killed, a link capped to 256 kbit/s.

Each test runs one lockstep episode of the same seed (12 robot processes, 4 per host; host
h runs the robots r with r % 3 == h - 1; paced to 10 steps/s, and as many steps as its
fault needs to be seen healed: `STEPS`) with one fault a second in, checks the outcome the
runtime promises and reports its figures: time to detect and to recover, robots lost and
rejoined, late answers, messages and score against the fault-free episode of the same seed
and steps (`swarm sim`'s, which a fault-free lockstep lab equals: where nobody was lost,
the faulted run must equal it too). The figures go to $SWARM_FAULT_FIGURES (a JSON file,
one key per fault) when it is set, and are printed (pytest -s).
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from swarm.commands import lab as labnet
from tests.integration.procs import group_alive
from tests.integration.test_swarm_up import sim_episode

SWARM = [sys.executable, "-m", "swarm.cli"]
HOSTS, ROBOTS, SEED = 3, 12, 2
PACE = 10.0  # steps per second at most
FAULT_AFTER_S = 1.0  # after every agent is live
# steps per fault: its second's wait, the fault, the detection and the rejoining (about 2 s
# after a partition heals, 4 s after a router restarts: docs/deploy.md), with room to spare
STEPS = {"partition": 200, "router": 150, "frozen": 100, "world": 100, "cap": 200}

# each test's lab has an id of its own (7c0N), so tests on two workers can run labs at once
pytestmark = [pytest.mark.skipif(labnet.can_run() is not None, reason=labnet.can_run() or ""),
              pytest.mark.timeout(600)]


class LabRun:
    """One `swarm lab up` (its own process group) with the lab id `lab_id`."""

    def __init__(self, tmp: Path, lab_id: str, steps: int, *extra: str) -> None:
        self.lab = labnet.Lab(HOSTS, lab_id)
        self.steps = steps
        self.dir = tmp / f"lab-{lab_id}"
        self.proc = subprocess.Popen(
            [*SWARM, "lab", "up", "--hosts", str(HOSTS), "--id", lab_id, "--robots",
             str(ROBOTS), "--steps", str(steps), "--seed", str(SEED), "--pace", str(PACE),
             "--json", "--run-dir",
             str(self.dir), *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            start_new_session=True)

    def wait_live(self, timeout: float = 120.0) -> float:
        log = self.dir / "world_server.log"
        end = time.monotonic() + timeout
        while "agents live" not in (log.read_text() if log.exists() else ""):
            assert time.monotonic() < end and self.proc.poll() is None, "the lab did not start"
            time.sleep(0.1)
        time.sleep(FAULT_AFTER_S)
        return time.time()

    def finish(self, timeout: float = 400.0) -> tuple[int, dict[str, Any] | None, str]:
        out, err = self.proc.communicate(timeout=timeout)
        data = json.loads(out.strip().splitlines()[-1]) if self.proc.returncode == 0 else None
        return self.proc.returncode, data, err

    def pids(self, i: int, word: str) -> list[int]:
        """Processes in host i's namespace whose command line holds `word`."""
        out = subprocess.run(["ip", "netns", "pids", self.lab.host(i)], capture_output=True,
                             text=True, check=False).stdout.split()
        found = []
        for p in out:
            try:
                if word in Path(f"/proc/{p}/cmdline").read_bytes().replace(b"\0", b" ").decode():
                    found.append(int(p))
            except OSError:
                pass
        return found

    def kill(self) -> None:
        if group_alive(self.proc.pid):
            os.killpg(self.proc.pid, signal.SIGKILL)
        if self.proc.poll() is None:
            self.proc.wait(timeout=10)
        labnet.remove(labnet.leftovers(self.lab.lab_id))


@pytest.fixture
def runs() -> Iterator[list[LabRun]]:
    made: list[LabRun] = []
    yield made
    for r in made:
        r.kill()


EQUAL = ("captures", "taken", "score", "utility", "triggers", "messages", "rounds")


def robots_of(host: int) -> set[int]:
    return {r for r in range(ROBOTS) if r % HOSTS == host - 1}


def _kss_at_the_end(data: dict[str, Any]) -> bool:
    import swarm.tasks  # noqa: F401 (the scenario's utility kinds)
    from swarm.coalition.kss import is_kss
    from swarm.model.problem import problem_from_json

    last = data["last_converged"]
    problem = problem_from_json(last["problem"])
    return is_kss(problem, np.array(last["assignment"]), np.full(problem.n_robots, 2))


def figures(name: str, data: dict[str, Any], fault_at: float,
            healed_at: float | None) -> dict[str, Any]:
    srv, ep = data["server"], data["episode"]
    base = sim_episode(SEED, ep["steps"])  # the fault-free episode
    lost = [e for e in srv["events"] if e["event"] == "lost"]
    back = [e for e in srv["events"] if e["event"] == "rejoined"]
    out = {
        "detect_s": round(min(e["time"] for e in lost) - fault_at, 2) if lost else None,
        "recover_s": (round(max(e["time"] for e in back) - healed_at, 2)
                      if back and healed_at is not None else None),
        "lost": sorted(set(srv["lost"])), "rejoined": sorted(set(srv["rejoined"])),
        "late_answers": sum(srv["late"].values()),
        "messages": ep["messages"], "messages_fault_free": base["messages"],
        "score": ep["score"], "score_fault_free": base["score"],
        "utility": round(ep["utility"], 2),
        "utility_fault_free": round(base["utility"], 2),
        "wall_s": round(ep["wall_s"], 1),
        "equals_fault_free": all(ep[k] == base[k] for k in EQUAL),
    }
    print(f"\n{name}: {json.dumps(out)}")
    path = os.environ.get("SWARM_FAULT_FIGURES")
    if path:
        doc = json.loads(Path(path).read_text()) if Path(path).exists() else {}
        doc[name] = out
        Path(path).write_text(json.dumps(doc, indent=1) + "\n")
    return out


def _completed(run: LabRun) -> dict[str, Any]:
    rc, data, err = run.finish()
    assert rc == 0 and data is not None, f"the lab failed ({rc}):\n{err[-3000:]}"
    assert data["episode"]["steps"] == run.steps and len(data["assignments"]) == run.steps
    assert _kss_at_the_end(data), "the last converged assignment is not KSS"
    return data


def test_a_host_partitioned_for_15_s_is_lost_then_rejoins(tmp_path, runs):
    run = LabRun(tmp_path, "7c01", STEPS["partition"])
    runs.append(run)
    t = run.wait_live()
    run.lab.partition(1)
    time.sleep(15)
    run.lab.heal(1)
    healed = time.time()
    data = _completed(run)
    f = figures("partition 15 s", data, t, healed)
    assert set(f["lost"]) == robots_of(1)  # the cut-off host's robots, and no other
    assert set(f["rejoined"]) == robots_of(1)
    assert f["detect_s"] is not None and f["detect_s"] <= 15.0


def test_a_host_router_killed_and_restarted(tmp_path, runs):
    run = LabRun(tmp_path, "7c02", STEPS["router"])
    runs.append(run)
    t = run.wait_live()
    (router,) = run.pids(2, "swarm.transport.router")
    os.kill(router, signal.SIGKILL)
    time.sleep(3)
    lab = run.lab
    subprocess.Popen([*lab.exec_prefix(lab.host(2)), sys.executable, "-m", "swarm.transport.router",
                      "--listen", lab.host_endpoint(2), "--connect", lab.hub_endpoint(2)],
                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                     start_new_session=True)  # removed with the namespace
    restarted = time.time()
    data = _completed(run)
    f = figures("router killed, restarted after 3 s", data, t, restarted)
    assert set(f["lost"]) == robots_of(2) and set(f["rejoined"]) == robots_of(2)


def test_an_agent_frozen_for_5_s_is_waited_for_or_lost_and_the_episode_goes_on(
        tmp_path, runs):
    run = LabRun(tmp_path, "7c03", STEPS["frozen"])
    runs.append(run)
    t = run.wait_live()
    pid = int((run.dir / "stats" / "agent-0.pid").read_text())
    os.kill(pid, signal.SIGSTOP)
    time.sleep(5)
    os.kill(pid, signal.SIGCONT)
    thawed = time.time()
    data = _completed(run)
    f = figures("agent 0 frozen 5 s", data, t, thawed)
    assert set(f["lost"]) <= {0}  # nobody else
    assert f["lost"] == f["rejoined"]
    if not f["lost"]:  # waited for: the fault-free episode, only longer
        assert f["equals_fault_free"], f


def test_the_world_server_killed_ends_the_lab_with_one_error_and_nothing_left(tmp_path, runs):
    run = LabRun(tmp_path, "7c04", STEPS["world"])
    runs.append(run)
    run.wait_live()
    (world,) = [p for p in _hub_pids(run) if " -m world_server " in _cmdline(p)]
    os.kill(world, signal.SIGKILL)
    rc, data, err = run.finish(timeout=120)
    assert rc == 2 and data is None
    errors = [line for line in err.splitlines() if "error" in line]
    assert len(errors) == 1 and "the world server failed" in errors[0], err[-2000:]
    end = time.monotonic() + 10
    while group_alive(run.proc.pid) and time.monotonic() < end:
        time.sleep(0.1)
    assert not group_alive(run.proc.pid), "the lab left processes behind"
    assert labnet.leftovers("7c04") == []


def test_a_link_capped_to_256_kbit_s(tmp_path, runs):
    run = LabRun(tmp_path, "7c05", STEPS["cap"])
    runs.append(run)
    t = run.wait_live()
    run.lab.cap(3)
    time.sleep(15)
    run.lab.uncap(3)
    data = _completed(run)
    f = figures("link capped to 256 kbit/s for 15 s", data, t, time.time())
    assert set(f["lost"]) <= robots_of(3)
    if not f["lost"]:
        assert f["equals_fault_free"], f


def _hub_pids(run: LabRun) -> list[int]:
    out = subprocess.run(["ip", "netns", "pids", run.lab.hub], capture_output=True, text=True,
                         check=False).stdout.split()
    return [int(p) for p in out]


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""
