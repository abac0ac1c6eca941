"""Start a program's entry point by name, in a process of its own.

`swarm up` forks each agent from a `multiprocessing` fork server that preloaded the agent
program; the target it hands over is `call`, which names the program instead of importing
it, so the front end never imports a program (docs/architecture.md, "Layers") and the
fork server's children unpickle nothing heavier than this module. Standard library only.

Every process a supervisor (`swarm up`, `swarm lab up`) starts ends when the supervisor
ends, however it ends: `supervise()` names the supervisor in the environment its children
inherit, and `leave_with_supervisor()`, which each program calls first (`call` does it for
the forked agents), watches it and, once it has gone, interrupts this process as Ctrl-C
would, so that its own clean-up runs (a recording closed), and ends it outright
ORPHAN_GRACE_S later.
"""
from __future__ import annotations

import gc
import importlib
import os
import select
import signal
import threading
import time
from typing import Any

SUPERVISOR_ENV = "SWARM_SUPERVISOR"  # the pid of the process that started this one
ORPHAN_GRACE_S = 5.0  # after the supervisor is gone: the clean-up's time, then os._exit
_watched: set[int] = set()  # the pid of each process here that watches its supervisor


def supervise() -> None:
    """Make this process the supervisor of every process it starts from now on."""
    os.environ[SUPERVISOR_ENV] = str(os.getpid())


def leave_with_supervisor() -> None:
    """End this process once its supervisor (`$SWARM_SUPERVISOR`, if set) has ended: a
    thread waits on the supervisor's pidfd (no pid reuse can fool it; polling where the
    system has no pidfd). Gone already: it ends now. Once per process."""
    text = os.environ.get(SUPERVISOR_ENV, "")
    me = os.getpid()
    if not text.isdigit() or int(text) == me or me in _watched:
        return
    _watched.add(me)
    if threading.current_thread() is threading.main_thread() \
            and signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        # a supervisor started in the background (a shell ignores Ctrl-C for those) or a
        # fork server leaves SIGINT ignored: this process must still take `_orphaned`'s
        signal.signal(signal.SIGINT, signal.default_int_handler)
    pid = int(text)
    fd: int | None = None
    try:
        fd = os.pidfd_open(pid)
    except ProcessLookupError:
        _orphaned()
        return
    except (AttributeError, OSError):
        fd = None
    threading.Thread(target=_watch, args=(pid, fd), name="supervisor-watch",
                     daemon=True).start()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _watch(pid: int, fd: int | None) -> None:
    if fd is not None:
        select.select([fd], [], [])  # readable once the process has ended
    else:
        while _alive(pid):
            time.sleep(0.5)
    _orphaned()


def _orphaned() -> None:
    """The supervisor is gone: Ctrl-C to this process (its main thread runs its clean-up),
    and os._exit after ORPHAN_GRACE_S whatever it does."""
    timer = threading.Timer(ORPHAN_GRACE_S, os._exit, args=(1,))
    timer.daemon = True
    timer.start()
    os.kill(os.getpid(), signal.SIGINT)


def call(module: str, function: str, *args: Any) -> Any:
    """`module.function(*args)`, importing `module` here (in the child), which ends with
    its supervisor (`leave_with_supervisor`)."""
    leave_with_supervisor()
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
    On the 50-step lockstep bench it lowered the peak PSS by about 4% with no measurable
    change in the agents' CPU, and a KS3 solve in one process by about a fifth."""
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
