"""`swarm bench dynamic|novel --scheduler ADDRESS`: the sweep on a Dask cluster (here a
loopback `LocalCluster` with 2 worker processes) gives the local `--jobs 1` episodes, but for
the wall-clock fields; a bad or unreachable scheduler ends with one line, not a traceback."""
from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

distributed = pytest.importorskip("distributed")

from swarm.bench import dynamic
from swarm.cli import main
from swarm.config import load_scenario
from swarm.errors import SwarmError
from tests.integration.procs import free_port

pytestmark = pytest.mark.timeout(180)


@pytest.fixture(scope="module")
def scheduler() -> Iterator[str]:
    # the scheduler's HTTP server on a free port: its default, 8787, is taken when the
    # other xdist worker runs this module's fixture too
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       host="127.0.0.1", dashboard_address="127.0.0.1:0")
    try:
        yield cluster.scheduler_address
    finally:
        cluster.close()


class _Bar:
    def __init__(self, total: int, desc: str) -> None:
        self.total, self.n, self.closed = total, 0, False

    def update(self, n: int) -> None:
        self.n += n

    def close(self) -> None:
        self.closed = True


def test_run_episodes_on_cluster_equal_local(scheduler: str,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    bars: list[_Bar] = []
    monkeypatch.setattr(dynamic, "progress", lambda total, desc: bars.append(_Bar(total, desc))
                        or bars[-1])  # what a terminal would show
    cfg = load_scenario("default").scaled(24)
    args = ([cfg], ["ks2", "greedy_ne"], [0, 1], 5)
    local = dynamic.run_episodes(*args, jobs=1)
    facts: dict[str, Any] = {}
    remote = dynamic.run_episodes(*args, jobs=1, scheduler=scheduler, cluster=facts)
    assert [(b.total, b.n, b.closed) for b in bars] == [(4, 4, True)] * 2
    assert dynamic.timeless(remote) == dynamic.timeless(local)
    assert [e["seed"] for e in remote[cfg.name]["ks2"]] == [0, 1]  # the local order
    assert all(e["wall_s"] > 0 for e in remote[cfg.name]["greedy_ne"])
    assert facts == {"scheduler": scheduler, "workers": 2, "threads": 2, "hosts": ["127.0.0.1"],
                     "code": dynamic.CODE}


def test_workers_with_other_code_are_refused(scheduler: str,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    """A worker keeps the swarm modules it imported first; a sweep on stale workers would not
    give this checkout's episodes, so it stops before submitting any."""
    monkeypatch.setattr(dynamic, "CODE", "0" * 12)  # this checkout "changed" since they started
    cfg = load_scenario("default").scaled(24)
    stale = r"2 of 2 Dask workers \(tcp:.*, \.\.\.\) run other swarm code"
    with pytest.raises(SwarmError, match=stale):
        dynamic.run_episodes([cfg], ["ks2"], [0], 2, jobs=1, scheduler=scheduler)


@pytest.mark.parametrize("kind,extra", [
    ("dynamic", ["--algos", "ks2,greedy_ne"]),
    ("novel", ["--algos", "ks2,fast_max_sum", "--seeds", "0,1", "--steps", "5"]),
])
def test_cli_sweep_on_cluster_equals_jobs_1(scheduler: str, tmp_path: Path, kind: str,
                                            extra: list[str]) -> None:
    runs = {}
    for where in (["--jobs", "1"], ["--scheduler", scheduler]):
        out = tmp_path / where[0].strip("-")
        assert main(["bench", kind, "--quick", *extra, *where, "--out", str(out)]) == 0
        runs[where[0]] = json.loads((out / f"{kind}.json").read_text())
    local, remote = runs["--jobs"], runs["--scheduler"]
    assert dynamic.timeless(remote["episodes"]) == dynamic.timeless(local["episodes"])
    assert remote["cluster"]["workers"] == 2 and "cluster" not in local
    assert remote["command"].endswith(f"--scheduler {scheduler} --out {tmp_path / 'scheduler'}")


def test_scheduler_and_jobs_exclude_each_other(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        main(["bench", "dynamic", "--jobs", "2", "--scheduler", "tcp://127.0.0.1:8786"])
    assert e.value.code == 2
    assert "not allowed with argument" in capsys.readouterr().err



@pytest.mark.parametrize("address,says", [
    ("tcp://127.0.0.1:{free}", "cannot reach the Dask scheduler at tcp://127.0.0.1:"),
    ("tcp://127.0.0.1:notaport", "bad Dask scheduler address"),
])
def test_bad_scheduler_is_one_line(tmp_path: Path, address: str, says: str) -> None:
    # the free port is picked when the test runs, not when it is collected (pytest-xdist's
    # workers each collect, and must collect the same tests)
    address = address.format(free=free_port())
    proc = subprocess.Popen([sys.executable, "-m", "swarm.cli", "bench", "dynamic", "--quick",
                             "--scheduler", address, "--out", str(tmp_path)], cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stderr is not None
        first = proc.stderr.readline()  # after the connect timeout at most
        said = time.monotonic()
        rest = proc.stderr.read()  # to the end: the process has exited
        proc.wait(timeout=60)
        exiting = time.monotonic() - said
    finally:
        proc.kill()
        proc.wait(timeout=10)
    assert proc.returncode == 2, first + rest
    lines = (first + rest).strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("swarm bench: error: " + says), lines
    # no wait at exit: a half-made Client collected then would wait 2 x the connect timeout
    assert exiting < dynamic.CONNECT_TIMEOUT_S, exiting
    assert not (tmp_path / "dynamic.json").exists()


def test_missing_extra_is_one_line(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # `import distributed` fails
    cfg = load_scenario("default").scaled(24)
    with pytest.raises(SwarmError) as e:
        dynamic.run_episodes([cfg], ["ks2"], [0], 2, jobs=1, scheduler="tcp://127.0.0.1:8786")
    assert str(e.value) == '--scheduler needs the cluster extra: pip install -e ".[cluster]"'


def test_local_sweep_never_loads_dask(tmp_path: Path) -> None:
    code = ("import sys; from swarm.cli import main; "
            f"rc = main(['bench', 'dynamic', '--quick', '--jobs', '1', '--algos', 'ks2', "
            f"'--seeds', '0', '--steps', '2', '--out', {str(tmp_path)!r}]); "
            "assert rc == 0, rc; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed')))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False,
                          timeout=120, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == "[]"
