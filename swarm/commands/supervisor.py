"""The processes of one run of `swarm up` or `swarm lab up`: started, watched, stopped.

`Supervisor` starts the world server, the Rerun bridge and the fleet as programs of their
own (`python -m ...`), and one process per robot forked from a fork server that has
imported the agent code once (`multiprocessing`'s "forkserver" start method): each agent
still is its own process with its own Zenoh session, but it starts in milliseconds and
shares the pages of the imported libraries with the others (docs/runtime.md, memory per
process). `close` stops them all: SIGTERM, then SIGKILL. Should the supervisor itself die
(SIGKILL, the OOM killer), each of them notices and ends within seconds
(`swarm.launch.leave_with_supervisor`).
"""
from __future__ import annotations

import multiprocessing
import os
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from swarm.launch import call, call_in_netns, call_niced, call_with_env, supervise

AGENT = "agent.runtime"  # the agent program, started by name (`swarm.launch.call`)
TARGET_AGENT = "agent.target"  # a TARGET robot's program


@dataclass(frozen=True)
class RunPlan:
    """What a run of `swarm up` (or `swarm lab up`) will start, from its arguments."""

    cfg: Any  # ScenarioCfg
    robots: int | None  # --robots as the world server takes it
    defenders: list[int]
    targets: list[int]
    run: str
    run_dir: Path
    rrd: Path
    steps: int
    summary: Path


class Supervisor:
    """The processes of one `swarm up` (or `swarm lab up`), stopped together (`close`);
    each of them also ends when this process does, however it ends (`swarm.launch`)."""

    def __init__(self, run_dir: Path) -> None:
        supervise()
        self.run_dir = run_dir
        self.procs: list[subprocess.Popen[bytes]] = []
        self.agents: list[Any] = []
        self._logs: list[Any] = []

    def spawn(self, name: str, argv: list[str], env: dict[str, str] | None = None,
              prefix: Sequence[str] = ()) -> subprocess.Popen[bytes]:
        """`python argv` logging to RUN_DIR/NAME.log; `prefix` goes before python (`ip
        netns exec NS` for a lab host)."""
        log = open(self.run_dir / f"{name}.log", "wb")  # noqa: SIM115 (closed in close())
        self._logs.append(log)
        proc = subprocess.Popen([*prefix, sys.executable, *argv], stdout=log,
                                stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL,
                                env=None if env is None else {**os.environ, **env})
        self.procs.append(proc)
        return proc

    def start_agents(self, robots: list[int], endpoint: str | Callable[[int], str], run: str,
                     program: str = AGENT, env_of: Any = None,
                     netns_of: Callable[[int], str] | None = None, nice: int = 0) -> None:
        """One process per robot running `program`'s `main_process` (a defender's agent,
        or `TARGET_AGENT`), forked from the fork server; `endpoint`: its router, or the
        robot's router by robot; `env_of(robot)`: what to add to its environment (its
        credentials), or None; `netns_of(robot)`: the network namespace it joins first (a
        lab host), or None; `nice`: how much lower its CPU priority is (os.nice)."""
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload([AGENT, TARGET_AGENT])
        stats = self.run_dir / "stats"
        stats.mkdir(exist_ok=True)
        prefix = "agent" if program == AGENT else "target"
        for old in (*stats.glob(f"{prefix}-*.json"), *stats.glob(f"{prefix}-*.pid")):
            old.unlink()  # a reused --run-dir: these files are this run's
        for r in robots:
            where = endpoint if isinstance(endpoint, str) else endpoint(r)
            body = (program, "main_process", r, [where], run, 120.0, str(stats),
                    str(self.run_dir / "agents.log"))
            env = {} if env_of is None else env_of(r)
            target: Callable[..., Any] = call
            args: tuple[Any, ...] = body
            if netns_of is not None:
                target, args = call_in_netns, (netns_of(r), env, *body)
            elif env_of is not None:
                target, args = call_with_env, (env, *body)
            if nice:
                target, args = call_niced, (nice, target, *args)
            p = ctx.Process(target=target, name=f"{prefix}-{r}", daemon=False, args=args)
            p.start()
            self.agents.append(p)

    def start_robots(self, plan: RunPlan, endpoint: str | Callable[[int], str],
                     envs: dict[str, dict[str, str]],
                     netns_of: Callable[[int], str] | None = None,
                     defender_nice: int = 0) -> None:
        """Every robot of `plan`: the defenders' agents, at `defender_nice` (os.nice: that
        much lower a CPU priority than the world's side), then the TARGETs', each with its
        team's entry of `envs` (user -> credentials; empty: none)."""
        n_swat = plan.cfg.swat.count
        self.start_agents(plan.defenders, endpoint, plan.run,
                          env_of=(lambda r: envs["swat" if r < n_swat else "scout"])
                          if envs else None, netns_of=netns_of, nice=defender_nice)
        self.start_agents(plan.targets, endpoint, plan.run, TARGET_AGENT,
                          env_of=(lambda r: envs["target"]) if envs else None,
                          netns_of=netns_of)

    def wait_agents(self, timeout: float) -> int:
        """Wait up to `timeout` seconds for the robots' agents to leave on their own (after
        the episode's end they write their stats and profiles, and go); the number still
        running, for `close` to stop."""
        end = time.monotonic() + timeout
        for a in self.agents:
            a.join(timeout=max(0.0, end - time.monotonic()))
        return sum(a.is_alive() for a in self.agents)

    def close(self, grace: float = 5.0) -> None:
        """Stop every process started here: SIGTERM, then SIGKILL after `grace` seconds."""
        alive = [p for p in self.procs if p.poll() is None]
        for p in alive:
            p.terminate()
        for a in self.agents:
            if a.is_alive():
                a.terminate()
        end = time.monotonic() + grace
        for p in alive:
            try:
                p.wait(timeout=max(0.0, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for a in self.agents:
            a.join(timeout=max(0.0, end - time.monotonic()))
            if a.is_alive():
                a.kill()
                a.join()
        if self.agents:  # the fork server too, now rather than when it notices we left
            from multiprocessing import forkserver

            stop = getattr(getattr(forkserver, "_forkserver", None), "_stop", None)
            if stop is not None:
                stop()
        for log in self._logs:
            log.close()
