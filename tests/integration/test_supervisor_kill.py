"""A killed `swarm up` leaves nothing behind: SIGKILL its process, as the OOM killer or a
`kill -9` would, and every process of the run (world server, Rerun bridge, fork server,
agents) ends within 15 s, each having closed what it was writing: the Rerun recording
verifies and the MCAP reads to its end."""
from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

from tests.integration.procs import group_alive
from tests.integration.test_swarm_up import RERUN, Up

LEFT_WITHIN_S = 15.0


def _of_run(pid: int) -> list[int]:
    """The processes that the supervisor `pid` started (they carry it in their environment)."""
    mark = f"SWARM_SUPERVISOR={pid}".encode()
    out = []
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit():
            try:
                if mark in (proc / "environ").read_bytes().split(b"\0"):
                    out.append(int(proc.name))
            except OSError:  # gone meanwhile, or not ours to read
                pass
    return out


def test_a_sigkilled_swarm_up_leaves_no_process_and_readable_recordings(tmp_path):
    mcap = tmp_path / "run.mcap"
    up = Up(tmp_path, "--steps", "3000", "--mcap", str(mcap))
    try:
        log = up.wait_live()
        assert "agents live" in log.read_text(), "the run did not start"
        time.sleep(3.0)  # a few hundred steps into the episode
        started = _of_run(up.proc.pid)
        assert len(started) >= 12, started  # 12 robots, the world server, the bridge, ...
        os.kill(up.proc.pid, signal.SIGKILL)
        up.proc.wait(timeout=10)
        end = time.monotonic() + LEFT_WITHIN_S
        while time.monotonic() < end and (group_alive(up.proc.pid) or _of_run(up.proc.pid)):
            time.sleep(0.2)
        assert not _of_run(up.proc.pid), "processes of the run outlived it"
        assert not group_alive(up.proc.pid)
    finally:
        up.kill()
    verify = subprocess.run([str(RERUN), "rrd", "verify", str(up.rrd)], check=False,
                            capture_output=True,
                            text=True, timeout=120)
    assert verify.returncode == 0, verify.stdout + verify.stderr
    from mcap.reader import make_reader

    with mcap.open("rb") as f:
        messages = sum(1 for _ in make_reader(f).iter_messages())
    assert messages > 0


def test_the_web_viewers_server_ends_with_its_bridge_even_when_the_bridge_is_sigkilled():
    import sys

    code = ("from swarm.viz.bridge import open_sinks; s = open_sinks('web', None, 9193); "
            "print(s.pid, flush=True); import time; time.sleep(60)")
    bridge = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                              stderr=subprocess.DEVNULL, text=True)
    server = None
    try:
        assert bridge.stdout is not None
        server = int(bridge.stdout.readline())
        assert _running(server)
        bridge.kill()  # no `finally` runs: the kernel must end the server
        bridge.wait(timeout=10)
        end = time.monotonic() + LEFT_WITHIN_S
        while time.monotonic() < end and _running(server):
            time.sleep(0.1)
        assert not _running(server), "the web viewer's server outlived its bridge"
    finally:
        bridge.kill()
        if server is not None and _running(server):
            os.kill(server, signal.SIGKILL)


def _running(pid: int) -> bool:
    """`pid` exists and is not a zombie."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except (OSError, IndexError):
        return False
