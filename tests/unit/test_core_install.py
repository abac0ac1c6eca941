"""The core install (`pip install swarm-kscoal`, no extras) is what an onboard computer runs:
numpy, scipy, msgpack and eclipse-zenoh. The plots and progress bars it leaves out fail in
one line or go without (docs/deploy.md). CI's aarch64 stage installs it from aarch64 wheels
and runs agents on it (.ci/aarch64)."""
from __future__ import annotations

import sys

import pytest

from swarm.bench import harness
from swarm.bench.aarch64 import NOT_ONBOARD, core_pins
from swarm.errors import SwarmError


def test_the_core_install_is_numpy_scipy_msgpack_and_zenoh_pinned_to_what_is_installed():
    import importlib.metadata as md

    pins = core_pins()
    names = [p.split("==")[0] for p in pins]
    assert names == ["eclipse-zenoh", "msgpack", "numpy", "scipy"]
    assert not {n.replace("-", "_") for n in names} & set(NOT_ONBOARD)
    assert all(p == f"{n}=={md.version(n)}" for p, n in zip(pins, names))


def test_plots_without_matplotlib_say_which_extra_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib raises
    with pytest.raises(SwarmError, match=r"swarm-kscoal\[bench\]"):
        harness.pyplot()


def test_a_progress_bar_without_tqdm_is_none(monkeypatch):
    monkeypatch.setitem(sys.modules, "tqdm", None)
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    assert harness.progress(3, "steps") is None
