"""Start a swarm by hand: a Zenoh router, the world server and one agent per defender,
each its own OS process, as a lab would start them on several hosts.

Shows what `swarm up` does for you, with the three commands a lab runs itself:

    swarm router --listen tcp/HOST:PORT                       # one per host
    python -m world_server --connect tcp/HOST:PORT --run RUN --robots N --steps S
    python -m agent --id I --connect tcp/HOST:PORT --run RUN  # one per defender robot

With `--robots N` the default scenario is scaled to N robots (`cfg.scaled(N)`): SWAT,
SCOUT and TARGET in the scenario's proportions. The defenders -- SWAT, then SCOUT -- are
world ids 0 .. swat + scout - 1 and each needs an agent; the world server simulates the
TARGET robots. Every child runs in its own session (process group), with
OPENBLAS_NUM_THREADS=1 and OMP_NUM_THREADS=1 (one numpy thread per agent), its output in a
log file; at the end, on an error and on Ctrl-C, every group is stopped (SIGTERM, then
SIGKILL), so nothing is left running.

    .venv/bin/python examples/by_hand.py                  # 12 robots, 20 steps, a free port
    .venv/bin/python examples/by_hand.py -n 8 -t 8 -p 7447 -r demo
    .venv/bin/python examples/listen.py -c tcp/127.0.0.1:7447 -r demo   # beside it

`--mixed sse4+sandybridge` runs every second agent as on another processor (numpy's SIMD
kernels and OpenBLAS's core type held back in its environment: `swarm.bench.processors`),
as a lab of mixed onboard computers would; the episode is the same (docs/determinism.md).

`--mixed aarch64` runs every second agent on an aarch64 onboard computer: Debian's arm64
Python under qemu-user with the core install (`pip install swarm-kscoal`, no extras) of
aarch64 wheels, built once into ~/.cache/swarm/aarch64 (`swarm.bench.aarch64`; needs
qemu-user-static and dpkg's arm64 architecture). The episode is the same again.

`--viewers 1` makes the world server wait, before its first step, for one viewer
(a `swarm viz` bridge, or `examples/listen.py --viewer`), so that it misses no step.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import FrameType
from typing import IO, Any

import swarm
from swarm.bench.processors import EMULATED

AARCH64 = "aarch64"

GRACE_S = 5.0  # how long a child gets to stop after SIGTERM before SIGKILL


def free_port() -> int:
    """A TCP port of 127.0.0.1 that nobody listens on now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Children:
    """The processes started here, each the leader of its own process group."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.procs: list[tuple[str, subprocess.Popen[bytes]]] = []
        self._logs: list[IO[bytes]] = []
        self.env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}

    def start(self, name: str, argv: list[str], env: dict[str, str] | None = None,
              cwd: Path | None = None) -> subprocess.Popen[bytes]:
        log = open(self.log_dir / f"{name}.log", "wb")  # noqa: SIM115 (closed in stop())
        self._logs.append(log)
        proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=log,
                                stderr=subprocess.STDOUT, env={**self.env, **(env or {})},
                                cwd=cwd, start_new_session=True)
        self.procs.append((name, proc))
        print(f"started {name} (pid {proc.pid}): {' '.join(argv[1:])}", flush=True)
        return proc

    def stop(self) -> None:
        """SIGTERM every group, SIGKILL what is left after GRACE_S, reap every child."""
        for _, proc in self.procs:
            if proc.poll() is None:
                _signal_group(proc, signal.SIGTERM)
        end = time.monotonic() + GRACE_S
        for _, proc in self.procs:
            try:
                proc.wait(timeout=max(0.0, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
        for name, proc in self.procs:
            if proc.poll() is None:
                print(f"{name} (pid {proc.pid}) ignored SIGTERM; killing it", flush=True)
            _signal_group(proc, signal.SIGKILL)  # also whatever the child started itself
            proc.wait()
        for log in self._logs:
            log.close()


def wait_all(procs: list[subprocess.Popen[bytes]], timeout: float) -> bool:
    """Wait up to `timeout` s for every one of `procs` to exit by itself; True if all did."""
    end = time.monotonic() + timeout
    for proc in procs:
        try:
            proc.wait(timeout=max(0.0, end - time.monotonic()))
        except subprocess.TimeoutExpired:
            return False
    return True


def _signal_group(proc: subprocess.Popen[bytes], sig: int) -> None:
    try:
        os.killpg(proc.pid, sig)  # start_new_session: the group id is the child's pid
    except (ProcessLookupError, PermissionError):
        pass  # the group is gone already


def wait_for_router(endpoint: str, router: subprocess.Popen[bytes], log: Path,
                    timeout: float) -> None:
    """Return once a Zenoh client session of `endpoint` opens; SwarmError otherwise."""
    from swarm.transport.zenoh import client_session

    end = time.monotonic() + timeout
    while True:
        if router.poll() is not None:
            raise swarm.SwarmError(f"the router exited (code {router.returncode}) before "
                                   f"listening on {endpoint}; its log:\n{tail(log, 3)}")
        try:
            client_session(endpoint).close()
            return
        except swarm.SwarmError:
            if time.monotonic() > end:
                raise
            time.sleep(0.2)


def tail(path: Path, lines: int = 15) -> str:
    text = path.read_text(errors="replace") if path.exists() else "(no log)"
    return "\n".join("    " + line for line in text.splitlines()[-lines:])


def _interrupt(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt  # SIGTERM to this script: clean up as on Ctrl-C


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description="router, world server and agents started by hand")
    p.add_argument("-n", "--robots", type=int, default=12,
                   help="robots in all, the scenario's team mix scaled (default: %(default)s)")
    p.add_argument("-t", "--steps", type=int, default=20, help="steps (default: %(default)s)")
    p.add_argument("-s", "--seed", type=int, default=0, help="seed (default: %(default)s)")
    p.add_argument("-p", "--port", type=int, default=0,
                   help="the router's TCP port on 127.0.0.1 (default 0: a free one)")
    p.add_argument("-r", "--run", default=None, help="run id (default: hand-<pid>)")
    p.add_argument("--scenario", default="default", help="scenario name or TOML path")
    p.add_argument("--viewers", type=int, default=0,
                   help="viewers the world server waits for before its first step")
    p.add_argument("--mixed", default=None,
                   choices=sorted(set(EMULATED) - {"native"}) + [AARCH64],
                   help="run every second agent (odd ids) as on this emulated processor, or "
                        "on aarch64 under qemu-user")
    p.add_argument("--deadline", type=float, default=None,
                   help="seconds the world server waits for a robot's answer before it goes "
                        "on without it (default: the world server's own)")
    p.add_argument("--log-dir", default=None, help="the children's logs (default: a temp dir)")
    p.add_argument("--timeout", type=float, default=300.0,
                   help="give up if the episode has not ended after this many seconds")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        cfg = swarm.load_scenario(args.scenario).scaled(args.robots)
    except swarm.SwarmError as e:
        print(f"error: {e}")
        return 2
    defenders = list(range(cfg.swat.count + cfg.scout.count))  # SWAT ids, then SCOUT ids
    port = args.port or free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    run = args.run or f"hand-{os.getpid()}"
    log_dir = Path(args.log_dir or tempfile.mkdtemp(prefix=f"swarm-{run}-"))
    log_dir.mkdir(parents=True, exist_ok=True)
    summary = log_dir / "summary.json"
    summary.unlink(missing_ok=True)
    print(f"{cfg.name} scaled to {args.robots}: {cfg.swat.count} SWAT + {cfg.scout.count} "
          f"SCOUT agents (ids 0..{defenders[-1]}), {cfg.target.count} TARGET simulated; "
          f"{args.steps} steps, run {run!r} on {endpoint}, logs in {log_dir}", flush=True)

    py = sys.executable  # the venv's python: the children import swarm from it
    other_python, other_env, other_cwd = [py], EMULATED.get(args.mixed or "native"), None
    if args.mixed == AARCH64:
        from swarm.bench.aarch64 import default_cache, prepare

        try:
            arm = prepare(default_cache())
        except swarm.SwarmError as e:
            print(f"error: no aarch64 agents: {e}")
            return 2
        # outside the checkout, which `python -m` would put first on the path
        other_python, other_env, other_cwd = arm.python(), arm.env_vars(), log_dir
        print(f"aarch64 agents: {' '.join(other_python)}, the core install {arm.site}",
              flush=True)
    children = Children(log_dir)
    previous = signal.signal(signal.SIGTERM, _interrupt)
    t0 = time.monotonic()
    try:
        router = children.start("router", [py, "-m", "swarm.cli", "router",
                                           "--listen", endpoint])
        wait_for_router(endpoint, router, log_dir / "router.log", timeout=30.0)
        print(f"router listening on {endpoint}", flush=True)
        world = children.start("world_server", [
            py, "-m", "world_server", "--connect", endpoint, "--run", run,
            "--scenario", args.scenario, "--robots", str(args.robots),
            "--steps", str(args.steps), "--seed", str(args.seed),
            "--viewers", str(args.viewers), "--summary", str(summary),
            *(() if args.deadline is None else ("--deadline", str(args.deadline)))])
        for robot in defenders:
            other = args.mixed is not None and robot % 2 == 1
            children.start(f"agent-{robot}", [*(other_python if other else [py]), "-m", "agent",
                                              "--id", str(robot), "--connect", endpoint,
                                              "--run", run],
                           env=other_env if other else None, cwd=other_cwd if other else None)
        print(f"waiting for the world server ({args.steps} steps)...", flush=True)
        try:
            code = world.wait(timeout=args.timeout)
        except subprocess.TimeoutExpired:
            print(f"error: the episode did not end within {args.timeout:g} s; stopping")
            return 1
        if code != 0 or not summary.exists():
            print(f"error: the world server failed (exit {code}); its log:\n"
                  f"{tail(log_dir / 'world_server.log')}")
            return 1
        agents = [p for name, p in children.procs if name.startswith("agent-")]
        wait_all(agents, timeout=GRACE_S)  # they leave on the episode's end
        report(json.loads(summary.read_text()), time.monotonic() - t0)
        return 0
    except KeyboardInterrupt:
        print("\ninterrupted: stopping every process", flush=True)
        return 130
    except swarm.SwarmError as e:
        print(f"error: {e}")
        return 1
    finally:
        # a second Ctrl-C (or SIGTERM) must not cut the clean-up short
        previous_int = signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        try:
            children.stop()
        finally:
            signal.signal(signal.SIGINT, previous_int)
            signal.signal(signal.SIGTERM, previous)


def report(data: dict[str, Any], wall_s: float) -> None:
    ep, srv = data["episode"], data["server"]
    print(f"episode: {ep['steps']} steps, captures {ep['captures']}, taken {ep['taken']}, "
          f"preserved {ep['preserved']}, score {ep['score']}, utility {ep['utility']:.3f}")
    print(f"coordination: {ep['triggers']} triggers, {ep['messages']} messages, "
          f"{ep['rounds']} rounds, {ep['converged']} converged")
    print(f"server: agents live after {srv['joined_s']:.1f} s, {srv['steps_per_s']:.2f} "
          f"steps/s, agents lost {srv['lost'] or 'none'}; {wall_s:.1f} s in all")


if __name__ == "__main__":
    raise SystemExit(main())
