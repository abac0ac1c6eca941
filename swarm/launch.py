"""Start a program's entry point by name, in a process of its own.

`swarm up` forks each agent from a `multiprocessing` fork server that preloaded the agent
program; the target it hands over is `call`, which names the program instead of importing
it, so the front end never imports a program (docs/architecture.md, "Layers") and the
fork server's children unpickle nothing heavier than this module. Standard library only.
"""
from __future__ import annotations

import importlib
from typing import Any


def call(module: str, function: str, *args: Any) -> Any:
    """`module.function(*args)`, importing `module` here (in the child)."""
    return getattr(importlib.import_module(module), function)(*args)
