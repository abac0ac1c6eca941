"""Fixtures the integration tests share."""
from __future__ import annotations

import signal
from collections.abc import Iterator
from typing import Any

import pytest


@pytest.fixture
def terminal_sigint() -> Iterator[None]:
    """Children get Ctrl-C as from a terminal. A test run launched in the background by a
    non-interactive shell (`cmd &`) has SIGINT ignored, an exec'd child inherits that, and
    Python then installs no KeyboardInterrupt handler, so a Ctrl-C test would fail (or test
    nothing). A handler here (not SIG_IGN) is reset to the default in every child."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


@pytest.fixture
def up() -> Iterator[list[Any]]:
    """The `swarm up` runs a test starts (tests.integration.test_swarm_up.Up), each killed
    with its process group at the test's end, whatever happens."""
    runs: list[Any] = []
    yield runs
    for r in runs:
        r.kill()
