"""Progress off a terminal: a long run in the background says how far it is."""
from __future__ import annotations

import pytest

from swarm.bench import harness


def test_off_a_terminal_progress_writes_a_line_a_tenth(capsys: pytest.CaptureFixture[str]) -> None:
    bar = harness.progress(40, "epochs", unit="epoch")  # pytest's stderr is not a terminal
    assert isinstance(bar, harness.LineProgress)
    for i in range(40):
        bar.set_postfix(val_init=f"{i / 100:.3f}")
        bar.update(1)
    bar.close()
    lines = capsys.readouterr().err.splitlines()
    assert [ln.split(" ")[1] for ln in lines] == [f"{n}/40" for n in range(4, 41, 4)]
    assert lines[-1].startswith("epochs: 40/40 epochs, ") and lines[-1].endswith("val_init=0.390")


def test_a_short_run_writes_every_update_and_close_the_last(
        capsys: pytest.CaptureFixture[str]) -> None:
    bar = harness.progress(5, "episodes")
    bar.update(1)
    bar.update(1)
    bar.close()  # stopped early: the last count is written once
    bar.close()
    assert [ln.split(",")[0] for ln in capsys.readouterr().err.splitlines()] == [
        "episodes: 1/5 episodes", "episodes: 2/5 episodes"]


def test_a_caller_with_its_own_lines_gets_none() -> None:
    assert harness.progress(5, "episodes", lines=False) is None
