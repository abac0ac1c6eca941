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
