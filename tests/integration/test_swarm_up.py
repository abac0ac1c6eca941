"""`swarm up` end to end: real processes, a real Zenoh router on a free loopback port
(multicast scouting off, as everywhere in the project), a real Rerun recording.

Each run is its own session (process group); the group is killed at the end whatever
happens, and the test checks that nothing of it is left running.
"""
from __future__ import annotations

import functools
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from swarm.config import load_scenario
from swarm.episode import run_episode
from tests.integration.procs import free_port, group_alive

SWARM = [sys.executable, "-m", "swarm.cli"]
RERUN = Path(sys.executable).parent / "rerun"
ROBOTS = 12  # default scenario scaled: 7 SWAT + 1 SCOUT + 4 TARGET, one process each
AGENTS = 8
TARGETS = 4




class Up:
    """One `swarm up` in its own process group."""

    def __init__(self, tmp: Path, *args: str, port: int | None = None) -> None:
        self.dir = tmp / "run"
        self.rrd = tmp / "swarm.rrd"
        self.port = port or free_port()
        self.argv = [*SWARM, "up", "--robots", str(ROBOTS), "--viewer", "none",
                     "--rrd", str(self.rrd), "--port", str(self.port), "--run-dir",
                     str(self.dir), "--json", *args]
        self.proc = subprocess.Popen(self.argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     start_new_session=True, text=True)

    def wait_live(self, timeout: float = 120.0) -> Path:
        """Wait until the world server logs that the agents are live; its log file."""
        log = self.dir / "world_server.log"
        end = time.monotonic() + timeout
        while time.monotonic() < end and "agents live" not in (log.read_text() if log.exists()
                                                               else ""):
            time.sleep(0.1)
        return log

    def finish(self, timeout: float = 240.0) -> dict:
        out, err = self.proc.communicate(timeout=timeout)
        assert self.proc.returncode == 0, f"swarm up failed ({self.proc.returncode}):\n{err}"
        return json.loads(out.strip().splitlines()[-1])

    def kill(self) -> None:
        if group_alive(self.proc.pid):
            os.killpg(self.proc.pid, signal.SIGKILL)
        if self.proc.poll() is None:
            self.proc.wait(timeout=10)


# The world server's deadline in the runs a test compares with `swarm sim`. At the 10 s
# default, a robot starved on a loaded machine (the suite runs three workers on two cores)
# can miss a step: the world goes on without its command and the run is no longer sim's.
# These runs wait longer, and `assert_same_episode` checks that no robot was late, so a lost
# message still fails them.
EXACT = ("--deadline", "60")


def assert_none_late(got: dict) -> None:
    """No robot missed the world server's deadline in the run `got` summarises."""
    assert got["server"]["late"] == {}, "a robot missed the world server's deadline"


@functools.cache
def sim_episode(seed: int, steps: int) -> dict[str, Any]:
    """`swarm sim`'s KS2 episode of the default scene scaled to ROBOTS (what a lockstep run
    of the same seed gives, on any plant and over any lab), as a dict; once per process."""
    return run_episode(load_scenario("default").scaled(ROBOTS), "ks2", seed,
                       steps=steps).as_dict()


def assert_same_episode(got: dict, algo: str, seed: int, steps: int, fields: tuple[str, ...],
                        **kwargs: Any) -> tuple[Any, list[list[int]]]:
    """The run's `fields` and every defender's task at each step equal `swarm sim`'s
    episode of the same algorithm, seed and steps; that episode and those tasks."""
    assert_none_late(got)
    cfg = load_scenario("default").scaled(ROBOTS)
    ids = list(range(cfg.swat.count + cfg.scout.count))
    sim_tasks: list[list[int]] = []
    want = run_episode(cfg, algo, seed, steps=steps,
                       on_assign=lambda s, t: sim_tasks.append([t.get(i, -1) for i in ids]),
                       **kwargs)
    for key in fields:
        assert got["episode"][key] == getattr(want, key), key
    assert got["assignments"] == sim_tasks
    return want, sim_tasks


def _assert_nothing_left(run: Up) -> None:
    end = time.monotonic() + 10
    while group_alive(run.proc.pid) and time.monotonic() < end:
        time.sleep(0.1)
    assert not group_alive(run.proc.pid), "swarm up left processes behind"


@pytest.mark.timeout(300)
def test_lockstep_run_equals_swarm_sim_with_one_process_per_robot(up, tmp_path):
    run = Up(tmp_path, *EXACT, "--steps", "20", "--clock", "lockstep", "--seed", "3", "--algo", "ks2")
    up.append(run)
    got = run.finish()
    _assert_nothing_left(run)

    _, sim_tasks = assert_same_episode(
        got, "ks2", 3, 20,
        ("captures", "taken", "preserved", "score", "utility", "triggers", "messages",
         "packets", "rounds", "converged", "score_trace"))
    assert any(t != -1 for step in sim_tasks for t in step)  # somebody did something

    stats_dir = run.dir / "stats"
    pids = {json.loads(p.read_text())["pid"] for p in stats_dir.glob("agent-*.json")}
    targets = [json.loads(p.read_text()) for p in stats_dir.glob("target-*.json")]
    target_pids = {t["pid"] for t in targets}
    # one OS process per robot of every team
    assert len(pids) == AGENTS and len(target_pids) == TARGETS and run.proc.pid not in pids
    assert not pids & target_pids and run.proc.pid not in target_pids
    for t in targets:  # each decided every step, on its own team's keys only
        assert t["steps"] == 20 and t["bad_messages"] == 0 and t["heavy_modules"] == []
        assert all("/target/" in k or k.endswith(("/world/info", "/end"))
                   for k in t["keys_read"]), t["keys_read"]
    assert got["server"]["lost"] == [] and got["server"]["late"] == {}
    quiet = 0
    for stats in (run.dir / "stats").glob("agent-*.json"):
        s = json.loads(stats.read_text())
        assert s["steps"] == 20 and s["missing_packets"] == 0 and s["control_drops"] == 0
        quiet += s["quiet_rounds"]
        _assert_phases(s)
    # the same episode while robots with nothing to do kept quiet (no answer to the clock)
    assert quiet > 0

    assert run.rrd.stat().st_size > 0
    verify = subprocess.run([str(RERUN), "rrd", "verify", str(run.rrd)], capture_output=True, check=False,
                            text=True, timeout=60)
    assert verify.returncode == 0, verify.stderr
    stats = subprocess.run([str(RERUN), "rrd", "stats", str(run.rrd)], capture_output=True, check=False,
                           text=True, timeout=60)
    assert stats.returncode == 0 and "chunk" in (stats.stdout + stats.stderr).lower()


@pytest.mark.timeout(300)
def test_nac_agents_in_lockstep_equal_swarm_sim(up, tmp_path):
    """Every agent runs the network (numpy) on the team graph of its own problem, so all
    start KS-COAL from the same k_i and nu_0 as the in-process run."""
    pytest.importorskip("torch")
    pytest.importorskip("torch_geometric")
    from swarm.nac.model import NacNet, export_npz

    model = tmp_path / "nac.npz"
    export_npz(NacNet(hidden=8, heads=2, seed=1), model, {"note": "untrained"})
    run = Up(tmp_path, *EXACT, "--steps", "12", "--clock", "lockstep", "--seed", "2", "--algo", "nac",
             "--model", str(model))
    up.append(run)
    got = run.finish()
    _assert_nothing_left(run)
    assert_same_episode(
        got, "nac", 2, 12,
        ("captures", "utility", "triggers", "messages", "packets", "rounds", "converged"),
        model=str(model))
    agents = [json.loads(p.read_text()) for p in (run.dir / "stats").glob("agent-*.json")]
    assert len(agents) == AGENTS
    assert all(a["heavy_modules"] == [] for a in agents), "an agent imported torch"


@pytest.mark.timeout(300)
@pytest.mark.parametrize("algo", ["hgan", "rl"])
def test_plan_agents_execute_the_shipped_networks_choice_as_swarm_sim_does(up, tmp_path, algo):
    """HGAN agents (the shipped model, numpy only) each compute the network's nu_0 and
    execute it; RL agents each the shipped policy's choice from their own observation: no
    packet is sent, and the clock settles each trigger after one round (in-process, neither
    reports a round)."""
    run = Up(tmp_path, *EXACT, "--steps", "12", "--clock", "lockstep", "--seed", "4", "--algo", algo)
    up.append(run)
    got = run.finish()
    _assert_nothing_left(run)
    want, sim_tasks = assert_same_episode(
        got, algo, 4, 12,
        ("captures", "score", "utility", "triggers", "messages", "packets", "score_trace"))
    ep = got["episode"]
    assert any(t != -1 for step in sim_tasks for t in step)
    assert ep["messages"] == 0 and ep["rounds"] == ep["triggers"] and want.rounds == 0
    agents = [json.loads(p.read_text()) for p in (run.dir / "stats").glob("agent-*.json")]
    assert len(agents) == AGENTS
    assert all(a["heavy_modules"] == [] and a["packets_sent"] == 0 for a in agents)


@pytest.mark.timeout(300)
@pytest.mark.parametrize("algo", ["greedy_ne", "fast_max_sum"])
def test_baseline_agents_in_lockstep_equal_swarm_sim(up, tmp_path, algo):
    """Each agent runs its own GreedyNeRobot (arbiters and relays included) or FmsRobot
    (the factors it hosts, relays) and its packets cross Zenoh as GneWirePackets or
    FmsWirePackets: the episode is the in-process one."""
    run = Up(tmp_path, *EXACT, "--steps", "15", "--clock", "lockstep", "--seed", "5",
             "--algo", algo)
    up.append(run)
    got = run.finish()
    _assert_nothing_left(run)
    _, sim_tasks = assert_same_episode(
        got, algo, 5, 15,
        ("captures", "score", "utility", "triggers", "messages", "packets", "rounds",
         "converged", "score_trace"))
    ep = got["episode"]
    assert ep["messages"] > 0 and any(t != -1 for step in sim_tasks for t in step)
    assert got["algo"] == algo


@pytest.mark.timeout(300)
def test_a_secure_run_equals_the_plain_one(up, tmp_path):
    """`--secure`: credentials made in the run directory, a router with mutual TLS and
    access control, every process its team's user (TARGETs included); the same episode."""
    pytest.importorskip("cryptography")
    run = Up(tmp_path, *EXACT, "--steps", "20", "--clock", "lockstep", "--seed", "3", "--secure")
    up.append(run)
    got = run.finish()
    _assert_nothing_left(run)
    assert_same_episode(
        got, "ks2", 3, 20,
        ("captures", "score", "utility", "triggers", "messages", "packets", "rounds",
         "score_trace"))
    assert got["server"]["late"] == {} and got["server"]["lost"] == []
    creds = run.dir / "credentials"
    assert {"ca.pem", "router-acl.json5", "swat.env", "target.key"} <= {f.name for f in creds.iterdir()}
    assert all(f.stat().st_mode & 0o077 == 0 for f in creds.glob("*.key"))
    targets = [json.loads(p.read_text()) for p in (run.dir / "stats").glob("target-*.json")]
    assert len(targets) == TARGETS and all(t["steps"] == 20 for t in targets)


@pytest.mark.timeout(300)
def test_a_killed_target_process_stops_its_robot_and_the_episode_goes_on(up, tmp_path):
    # a headless lockstep run's default is one priority: ask for the realtime default's
    run = Up(tmp_path, "--steps", "150", "--clock", "lockstep", "--seed", "1",
             "--defender-nice", "10")
    up.append(run)
    run.wait_live()
    victim = run.dir / "stats" / f"target-{AGENTS}.pid"  # the first TARGET robot
    end = time.monotonic() + 60
    while not victim.exists() and time.monotonic() < end:
        time.sleep(0.1)
    assert victim.exists(), "TARGET robot never started"
    # the defenders run --defender-nice nicer than the world's side, of which the TARGET
    # processes are part (docs/runtime.md, "The world keeps time")
    defender = int((run.dir / "stats" / "agent-0.pid").read_text())
    here = os.getpriority(os.PRIO_PROCESS, 0)
    assert os.getpriority(os.PRIO_PROCESS, defender) == min(here + 10, 19)
    assert os.getpriority(os.PRIO_PROCESS, int(victim.read_text())) == here
    time.sleep(0.5)  # (as the defender's test: the episode is under way, far from its end)
    os.kill(int(victim.read_text()), signal.SIGKILL)
    got = run.finish()
    _assert_nothing_left(run)
    assert got["server"]["lost"] == [AGENTS]
    assert len(got["episode"]["score_trace"]) == 150 and got["target_agents"] == TARGETS
    assert "TARGET robot 8 lost" in (run.dir / "world_server.log").read_text()


@pytest.mark.timeout(300)
def test_a_killed_agent_is_noticed_and_the_episode_goes_on(up, tmp_path):
    run = Up(tmp_path, "--steps", "150", "--clock", "lockstep", "--seed", "1")
    up.append(run)
    log = run.wait_live()
    victim = run.dir / "stats" / "agent-2.pid"
    assert victim.exists(), "agent 2 never started"
    time.sleep(0.5)
    os.kill(int(victim.read_text()), signal.SIGKILL)
    got = run.finish()
    _assert_nothing_left(run)
    assert got["server"]["lost"] == [2]
    assert len(got["episode"]["score_trace"]) == 150
    tasks = got["assignments"]
    assert tasks[-1][2] == -1  # the lost robot is no longer in the team's problem
    assert "robot 2 lost" in log.read_text()


@pytest.mark.timeout(300)
def test_realtime_clock_runs_on_the_wall_clock(up, tmp_path):
    """The world steps on the wall clock; the agents coordinate on their own (rounds with
    packets heard, more than one round a trigger) and every command is taken."""
    run = Up(tmp_path, "--steps", "6", "--clock", "realtime")
    up.append(run)
    t0 = time.monotonic()
    got = run.finish()
    _assert_nothing_left(run)
    assert got["clock"] == "realtime" and len(got["episode"]["score_trace"]) == 6
    assert got["episode"]["wall_s"] >= 6 * 0.9  # dt = 1 s per step
    assert time.monotonic() - t0 >= 6
    stats = [json.loads(p.read_text()) for p in (run.dir / "stats").glob("agent-*.json")]
    assert len(stats) == AGENTS
    triggers = sum(a["triggers"] for a in stats)
    assert triggers >= 2 * AGENTS  # steps 0 and 5
    assert sum(a["rounds"] for a in stats) > triggers
    assert sum(a["packets_heard"] for a in stats) > 0
    for s in stats:
        _assert_phases(s)
    # every defender's command came within its step
    assert not set(got["server"]["late"]) & {str(r) for r in range(AGENTS)}


def _assert_phases(s):
    """An agent's main-thread CPU by phase: each phase ran, and they are parts of the
    main thread's time, which is part of the process's."""
    phases = [s[f"cpu_{k}_s"] for k in ("setup", "decode", "view", "trigger", "receive",
                                        "coalition", "send", "motion")]
    assert all(p > 0 for p in phases), phases
    assert sum(phases) <= s["cpu_main_s"] + 1e-6 and s["cpu_main_s"] <= s["cpu_s"] + 0.02


@pytest.mark.timeout(300)
def test_junk_and_impossible_views_are_dropped_and_counted(up, tmp_path):
    """Bytes that are not messages, an old schema, and a view no agent can build a problem
    from (published on the agents' own control keys mid-run): every agent keeps going, the
    episode ends equal to `swarm sim`, and the drops are counted."""
    import msgpack

    from swarm.protocol import keys
    from swarm.protocol.codec import SCHEMA, encode
    from swarm.protocol.messages import TeamView
    from swarm.transport.zenoh import client_session

    run = Up(tmp_path, "--steps", "120", "--seed", "5", "--run", "junk")
    up.append(run)
    run.wait_live()
    session = client_session(f"tcp/127.0.0.1:{run.port}")
    try:
        impossible = TeamView(step=10**6, time=0.0, trigger=-1, size=100.0, ids=(0,),
                              is_scout=(False,), pose=((1.0, 1.0, 0.0),), speed=(1.0,), tasks=(-1,),
                              target_ids=(), target_pos=(), target_speed=0.9,
                              region_centers=((1.0, 1.0),) * 101, region_half=1.0,
                              region_uncertainty=(0.5,) * 101, grid=0, cell_age=(), cell=5.0,
                              resources=(), cluster_means=(), cluster_std=(), cluster_weight=(),
                              cluster_count=())
        for team in ("swat", "scout"):
            for key in (keys.team_view("junk", team), keys.round_go("junk", team)):
                session.put(key, b"\xc1 not msgpack")
                session.put(key, msgpack.packb([SCHEMA + 7, "view", []]))
            session.put(keys.team_view("junk", team), encode(impossible))
    finally:
        session.close()
    got = run.finish()
    _assert_nothing_left(run)
    cfg = load_scenario("default").scaled(ROBOTS)
    want = run_episode(cfg, "ks2", 5, steps=120)
    assert got["episode"]["utility"] == want.utility
    assert got["episode"]["score_trace"] == want.score_trace
    stats = [json.loads(p.read_text()) for p in (run.dir / "stats").glob("agent-*.json")]
    assert len(stats) == AGENTS
    assert all(s["control_drops"] >= 2 and s["bad_messages"] >= 1 for s in stats)
