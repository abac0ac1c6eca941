"""An algorithm of one's own (examples/priority_greedy.py), defined in one module and named in
$SWARM_PLUGINS, runs everywhere a built-in one does: `swarm solve`, and `swarm up` with one
process per robot, where it gives `swarm sim`'s episode (swarm.coalition.registry)."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from swarm.coalition.algorithms import algorithm, names, solve
from swarm.coalition.registry import PLUGINS_ENV, load_plugins
from swarm.errors import SwarmError
from swarm.tasks import load_problem
from tests.integration.test_swarm_up import EXACT, Up, _assert_nothing_left, assert_same_episode

ROOT = Path(__file__).resolve().parents[2]
PLUGIN = str(ROOT / "examples" / "priority_greedy.py")
PROBLEM = ROOT / "examples" / "problems" / "three_robots.json"


@pytest.fixture
def plugin(monkeypatch):
    monkeypatch.setenv(PLUGINS_ENV, PLUGIN)  # for the children
    load_plugins(PLUGIN)  # and here, for the in-process reference
    return algorithm("priority_greedy")


def test_swarm_solve_runs_the_plugin_and_prints_its_assignment(plugin):
    out = subprocess.run([sys.executable, "-m", "swarm.cli", "solve", str(PROBLEM), "--algo",
                          "priority_greedy", "--json"], capture_output=True, text=True,
                         timeout=120, check=False, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout)
    want = solve(load_problem(PROBLEM), "priority_greedy")
    assert got["algo"] == "priority_greedy" and got["converged"]
    assert got["utility"] == want.utility and len(got["assignment"]) == 3
    assert "priority_greedy" in names(agents=True) and plugin.family == "example"


def test_an_unknown_plugin_is_one_clear_line():
    with pytest.raises(SwarmError, match="cannot load the algorithm plugin 'no_such_module'"):
        load_plugins("no_such_module")
    out = subprocess.run([sys.executable, "-m", "swarm.cli", "solve", str(PROBLEM)],
                         capture_output=True, text=True, timeout=120, check=False, cwd=ROOT,
                         env={**__import__("os").environ, PLUGINS_ENV: "no_such_module"})
    assert out.returncode != 0 and "Traceback" not in out.stderr
    assert "cannot load the algorithm plugin 'no_such_module'" in out.stderr


@pytest.mark.timeout(300)
def test_swarm_up_runs_the_plugin_one_process_per_robot_as_swarm_sim(plugin, up, tmp_path):
    run = Up(tmp_path, *EXACT, "--steps", "12", "--clock", "lockstep", "--seed", "1", "--algo",
             "priority_greedy")
    up.append(run)
    got = run.finish()
    _assert_nothing_left(run)
    _, tasks = assert_same_episode(got, "priority_greedy", 1, 12,
                                   ("captures", "utility", "triggers", "messages", "rounds",
                                    "converged"))
    assert any(t != -1 for step in tasks for t in step)
    assert got["episode"]["messages"] > 0  # the agents spoke, over Zenoh
