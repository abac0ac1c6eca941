"""Start a program's entry point by name, in a process of its own.

`swarm up` forks each agent from a `multiprocessing` fork server that preloaded the agent
program; the target it hands over is `call`, which names the program instead of importing
it, so the front end never imports a program (docs/architecture.md, "Layers") and the
fork server's children unpickle nothing heavier than this module. Standard library only.
"""
from __future__ import annotations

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
