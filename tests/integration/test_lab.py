"""`swarm lab`: hosts as network namespaces on this machine (needs root, iproute2). A lab
run equals `swarm up` with the same seed; nothing is left behind, after a run or a crash."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from swarm.commands import lab as labnet
from tests.integration.procs import group_alive
from tests.integration.test_swarm_up import EXACT, assert_same_episode

SWARM = [sys.executable, "-m", "swarm.cli"]

# each test's labs have ids of their own, so tests on two workers can run labs at once
pytestmark = pytest.mark.skipif(labnet.can_run() is not None, reason=labnet.can_run() or "")


def _ours(lab_id: str) -> list[str]:
    return labnet.leftovers(lab_id)


@pytest.fixture
def lab_ids() -> Iterator[list[str]]:
    """Lab ids a test uses; whatever they left is removed (and the test then fails on it)."""
    ids: list[str] = []
    yield ids
    for i in ids:
        labnet.remove(_ours(i))


def _run(argv: list[str], timeout: float = 300) -> dict:
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    finally:
        if group_alive(proc.pid):
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 0, f"{argv[3:5]} failed ({proc.returncode}):\n{err[-3000:]}"
    return json.loads(out.strip().splitlines()[-1])


@pytest.mark.timeout(600)
def test_a_lab_run_over_three_hosts_plain_and_secure_equals_swarm_sim(tmp_path, lab_ids):
    """12 robot processes over 3 namespaces (4 each), the world server on the hub: the
    lockstep episode is `swarm sim`'s with the same seed, step by step, plain and with
    `--secure` (mutual TLS between every process and its router and between the routers,
    access control on every router), and the lab leaves no namespace and no process."""
    lab_ids += ["7a01", "7a04"]
    common = ["--robots", "12", "--steps", "15", "--seed", "2", "--json", *EXACT]
    lab = _run([*SWARM, "lab", "up", "--hosts", "3", "--id", "7a01", "--run-dir",
                str(tmp_path / "lab"), *common])
    secure = _run([*SWARM, "lab", "up", "--hosts", "3", "--id", "7a04", "--secure",
                   "--run-dir", str(tmp_path / "secure"), *common])
    assert _ours("7a01") == [] and _ours("7a04") == []
    assert lab["lab"]["hosts"] == 3 and not lab["lab"]["secure"] and secure["lab"]["secure"]
    assert sorted(set(lab["lab"]["placement"].values())) == [1, 2, 3]
    for run in (lab, secure):
        assert_same_episode(run, "ks2", 2, 15, (
            "captures", "taken", "score", "utility", "triggers", "messages", "packets", "rounds",
            "converged", "score_trace"))
        assert run["server"]["lost"] == []
    assert lab["episode"]["messages"] > 0
    # the placement as an inventory, in deploy/inventory.toml's format
    import tomllib

    inv = tomllib.loads(Path(lab["lab"]["inventory"]).read_text())
    deploy = tomllib.loads((Path(__file__).parents[2] / "deploy" / "inventory.toml").read_text())
    assert set(inv["hosts"]["h1"]) == set(deploy["hosts"]["ugv-00"]) == {"address", "runs",
                                                                        "robots"}
    assert inv["hosts"]["h2"]["robots"] == [1, 4, 7, 10]
    assert inv["hosts"]["base"]["runs"] == ["router", "world_server", "viz"]
    # the secure lab's routers spoke TLS with client certificates and checked passwords
    where = tmp_path / "secure" / "credentials"
    config = (where / "router-acl.json5").read_text()
    assert '"enable_mtls": true' in config and '"default_permission": "deny"' in config
    assert all((where / f"{u}.pem").is_file() for u in ("router", "swat", "world"))


@pytest.mark.timeout(300)
def test_ctrl_c_stops_every_process_and_removes_the_hosts(tmp_path, lab_ids, terminal_sigint):
    lab_ids.append("7a05")
    run_dir = tmp_path / "run"
    proc = subprocess.Popen([*SWARM, "lab", "up", "--hosts", "2", "--id", "7a05", "--robots",
                             "12", "--steps", "2000", "--pace", "10", "--run-dir", str(run_dir)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        log = run_dir / "world_server.log"
        end = time.monotonic() + 120
        while "agents live" not in (log.read_text() if log.exists() else ""):
            assert time.monotonic() < end and proc.poll() is None
            time.sleep(0.1)
        assert len(_ours("7a05")) == 3
        os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C sends
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 130 and "interrupted" in err
        end = time.monotonic() + 10
        while group_alive(proc.pid) and time.monotonic() < end:
            time.sleep(0.1)
        assert not group_alive(proc.pid) and _ours("7a05") == []
    finally:
        if group_alive(proc.pid):
            os.killpg(proc.pid, signal.SIGKILL)


def test_lab_down_removes_what_a_crashed_lab_left(lab_ids):
    """`swarm lab down --id` removes that lab's namespaces and stops what runs in them, and
    leaves another lab alone; without --id it takes every lab's (`leftovers()`: the same
    removal, over every lab's namespaces; not run here, where other tests' labs may run)."""
    lab_ids += ["7a02", "7a06"]
    lab, other = labnet.Lab(2, "7a02"), labnet.Lab(1, "7a06")
    lab.up()
    other.up()
    assert len(_ours("7a02")) == 3 and len(_ours("7a06")) == 2
    assert set(_ours("7a02")) | set(_ours("7a06")) <= set(labnet.leftovers())
    sleeper = subprocess.Popen(["ip", "netns", "exec", lab.host(1), "sleep", "600"],
                               start_new_session=True)
    try:
        out = subprocess.run([*SWARM, "lab", "down", "--id", "7a02"], capture_output=True,
                             text=True, timeout=60, check=False)
        assert out.returncode == 0 and "removed 3 namespace(s)" in out.stdout
        assert _ours("7a02") == []
        assert sleeper.wait(timeout=10) is not None  # the process inside was stopped
        assert len(_ours("7a06")) == 2  # the other lab is untouched
    finally:
        if sleeper.poll() is None:
            sleeper.kill()


LISTEN = ("import socket, sys; s = socket.socket(); s.bind((sys.argv[1], 7999)); s.listen(8)\n"
          "while True: s.accept()[0].close()")
CONNECT = ("import socket, sys; socket.create_connection((sys.argv[1], 7999), timeout=1.5)")


def test_the_lab_links_and_faults(lab_ids):
    """Host i reaches the hub on its link (TCP); a blackhole partition cuts it silently
    and healing restores it; a tbf cap is applied and removed."""
    lab_ids.append("7a03")
    lab = labnet.Lab(2, "7a03")
    lab.up()
    servers = [subprocess.Popen(["ip", "netns", "exec", lab.hub, sys.executable, "-c", LISTEN,
                                 lab.hub_address(i)]) for i in (1, 2)]
    try:
        def reach(i: int) -> bool:
            return subprocess.run(["ip", "netns", "exec", lab.host(i), sys.executable, "-c",
                                   CONNECT, lab.hub_address(i)], capture_output=True,
                                  check=False, timeout=30).returncode == 0

        end = time.monotonic() + 10
        while not reach(1) and time.monotonic() < end:  # the listeners are starting
            time.sleep(0.2)
        assert reach(1) and reach(2)
        lab.partition(1)
        assert not reach(1) and reach(2)
        lab.heal(1)
        assert reach(1)
        lab.cap(2)
        qdisc = subprocess.run(["ip", "netns", "exec", lab.host(2), "tc", "qdisc", "show"],
                               capture_output=True, text=True, check=False).stdout
        assert "tbf" in qdisc and "256Kbit" in qdisc
        lab.uncap(2)
        assert reach(2)
    finally:
        for srv in servers:
            srv.kill()
            srv.wait()
        lab.down()
    assert _ours("7a03") == []


def test_the_lab_refuses_clearly_without_root(monkeypatch):
    monkeypatch.setattr(os, "geteuid", lambda: 1000)
    assert labnet.can_run() == "swarm lab needs root (network namespaces): run it with sudo"
    from swarm.cli import main

    assert main(["lab", "down"]) == 2


def test_a_lab_with_no_hosts_is_refused():
    with pytest.raises(Exception, match="--hosts must be in 1..250"):
        labnet.Lab(0)
