"""The README tells the truth: its Python snippet runs, and its quick start prints what
the README shows (but for wall-clock figures)."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
README = (ROOT / "README.md").read_text()
CLOCK = re.compile(r"\d+(\.\d+)? (s|steps/s)\b|wall \S+|after \S+ s")


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", README, flags=re.DOTALL)


def _console(command: str) -> list[str]:
    """The README's lines of output under `$ command`."""
    for block in _blocks("console"):
        lines = block.splitlines()
        if lines and lines[0] == f"$ {command}":
            return lines[1:]
    raise AssertionError(f"the README shows no output of {command!r}")


def _timeless(lines: list[str]) -> list[str]:
    return [CLOCK.sub("#", line) for line in lines]


@pytest.mark.parametrize("command", ["swarm solve examples/problems/three_robots.json",
                                     "swarm sim --robots 40 --steps 50"])
def test_the_quick_start_prints_what_the_readme_shows(command):
    argv = [sys.executable, "-m", "swarm.cli", *command.split()[1:]]
    out = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=300,
                         check=False)
    assert out.returncode == 0, out.stderr
    got = (out.stdout + out.stderr).splitlines()
    assert _timeless(got) == _timeless(_console(command))


def test_the_python_snippet_runs(capsys, monkeypatch):
    (snippet, *_) = [b for b in _blocks("python") if "import swarm" in b]
    monkeypatch.chdir(ROOT)
    exec(compile(snippet, "README.md", "exec"), {})  # noqa: S102 (the README's own code)
    printed = capsys.readouterr().out.splitlines()
    assert len(printed) == 2
