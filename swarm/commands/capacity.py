"""Whether this machine can hold a `swarm up` before anything is started.

The estimate comes from per-process costs measured with `benchmarks/bench_up.py` and
`ps` (docs/runtime.md, "Refusing what does not fit"):

- memory: `AGENT_PSS` per agent process (proportional set size: the pages an agent shares
  with the others through the fork server count once, divided among them) plus `BASE_PSS`
  for the router, world server, Rerun bridge and fork server;
- threads: `AGENT_THREADS` per agent (its main thread and its Zenoh session's runtime),
  against the kernel's `threads-max` and `pid_max` and the user's process limit
  (`RLIMIT_NPROC` counts threads).

A request that does not fit is refused in one line that names the estimate, what the
machine has, and `--force`.
"""
from __future__ import annotations

import os
import resource
from dataclasses import dataclass
from pathlib import Path

from swarm.errors import SwarmError

MIB = 1 << 20
GIB = 1 << 30
AGENT_PSS = 20 * MIB  # at 170 robots: 13.6 MiB mean early, 2.42 GiB over 125 at the peak
BASE_PSS = 400 * MIB  # swarm up (router) 122 + world server 108 + bridge 122 MiB, measured
AGENT_THREADS = 20  # threads per agent process at 170 robots: 11 to 19 (/proc status)
OTHER_PROCESSES = 4  # world server, bridge, fork server, this process (the router)
MEMORY_SHARE = 0.9  # of MemAvailable: leave the rest to the system


@dataclass(frozen=True)
class Estimate:
    agents: int
    memory: int  # bytes
    processes: int
    threads: int


@dataclass(frozen=True)
class Machine:
    memory: int | None  # MemAvailable, bytes (None: unknown)
    threads: int | None  # what the tightest of threads-max, pid_max, RLIMIT_NPROC allows


def estimate(agents: int) -> Estimate:
    return Estimate(agents, BASE_PSS + agents * AGENT_PSS, agents + OTHER_PROCESSES,
                    agents * AGENT_THREADS + 64)


def this_machine() -> Machine:
    return Machine(_mem_available(), _thread_limit())


def check(agents: int, force: bool = False, machine: Machine | None = None) -> Estimate:
    """The estimate for `agents` agent processes; SwarmError (one line) when this machine
    cannot hold it, unless `force`."""
    need = estimate(agents)
    have = machine or this_machine()
    short = []
    if have.memory is not None and need.memory > MEMORY_SHARE * have.memory:
        short.append(f"about {_size(need.memory)} of memory ({_size(AGENT_PSS)} per agent) "
                     f"where {_size(have.memory)} is available")
    if have.threads is not None and need.threads > have.threads:
        short.append(f"about {need.threads:,} threads ({AGENT_THREADS} per agent) where the "
                     f"limit is {have.threads:,}")
    if short and not force:
        raise SwarmError(f"{agents:,} agent processes need {' and '.join(short)}; nothing was "
                         f"started: use fewer --robots, or --force to start them anyway")
    return need


def _mem_available() -> int | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _thread_limit() -> int | None:
    limits = []
    for name in ("threads-max", "pid_max"):
        try:
            limits.append(int(Path(f"/proc/sys/kernel/{name}").read_text().split()[0]))
        except (OSError, ValueError, IndexError):
            pass
    soft, _ = resource.getrlimit(resource.RLIMIT_NPROC)
    if soft != resource.RLIM_INFINITY and os.geteuid() != 0:
        limits.append(int(soft))  # root is not held to RLIMIT_NPROC
    return min(limits) if limits else None


def _size(n: int) -> str:
    if n >= 1 << 40:
        return f"{n / (1 << 40):.1f} TiB"
    if n >= GIB:
        return f"{n / GIB:.1f} GiB"
    return f"{n / MIB:.0f} MiB"


__all__ = ["Estimate", "Machine", "check", "estimate", "this_machine"]
