"""Start a program's entry point by name, in a process of its own.

`swarm up` forks each agent from a `multiprocessing` fork server that preloaded the agent
program; the target it hands over is `call`, which names the program instead of importing
it, so the front end never imports a program (docs/architecture.md, "Layers") and the
fork server's children unpickle nothing heavier than this module. Standard library only.
"""
from __future__ import annotations

import gc
import importlib
import os
from typing import Any


def call(module: str, function: str, *args: Any) -> Any:
    """`module.function(*args)`, importing `module` here (in the child)."""
    return getattr(importlib.import_module(module), function)(*args)


def call_with_env(env: dict[str, str], module: str, function: str, *args: Any) -> Any:
    """`call` with `env` added to this process's environment first (a robot's credentials,
    set before it opens its session)."""
    os.environ.update(env)
    return call(module, function, *args)


def call_niced(niceness: int, target: Any, *args: Any) -> Any:
    """`target(*args)` at `niceness` more than this process's (os.nice): a robot process
    that yields the CPU to the live viewer (swarm up, docs/runtime.md)."""
    os.nice(niceness)
    return target(*args)


GC_THRESHOLDS = (10_000, 20, 20)  # Python's default: (700, 10, 10)


def settle_gc() -> None:
    """Once a process is set up, before its main loop: what exists now (modules, sessions,
    the run's config) lives as long as the process, so the cycle collector stops tracing
    it (gc.freeze; nor does it write to those pages, which a forked child shares with its
    parent), and it collects the young generation every 10,000 allocations instead of
    700. What a coalition round drops (chains, packets) is freed by reference counting;
    the collector only looks for cycles, and KS-COAL allocates a tuple or more per chain.
    Measured (docs/runtime.md): on the 50-step lockstep bench, peak PSS 2.22-2.26 against
    2.32-2.33 GiB, agent CPU not measurably changed; KS3 in one process 1.95 s against 2.55
    s (medians of five runs)."""
    gc.freeze()
    gc.set_threshold(*GC_THRESHOLDS)


CLONE_NEWNET = 0x40000000


def join_netns(name: str) -> None:
    """Move this process into the network namespace `name` (/run/netns/NAME, as `ip netns
    add` makes it): call it in a fresh child, before any thread or socket exists. OSError
    where the namespace is missing or the process may not (it needs CAP_SYS_ADMIN)."""
    import ctypes

    fd = os.open(f"/run/netns/{name}", os.O_RDONLY)
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.setns(fd, CLONE_NEWNET) != 0:
            err = ctypes.get_errno()
            raise OSError(err, f"setns into network namespace {name}: {os.strerror(err)}")
    finally:
        os.close(fd)


def call_in_netns(netns: str, env: dict[str, str], module: str, function: str,
                  *args: Any) -> Any:
    """`call_with_env` inside the network namespace `netns` (a lab host, swarm lab up)."""
    join_netns(netns)
    return call_with_env(env, module, function, *args)
