"""The CLI's contract: JSON fields of `swarm solve`, one-line errors and exit codes."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from swarm.cli import main
from tests.unit.model.test_problem_file import CASES, EXAMPLE, _broken

FIELDS = {"assignment", "utility", "best_held", "messages", "packets", "rounds", "converged", "consensus",
          "wall_s"}


@pytest.fixture
def example(tmp_path):
    path = tmp_path / "p.json"
    path.write_text(json.dumps(EXAMPLE))
    return path


@pytest.mark.parametrize("algo", ["ks", "ks3", "random_k", "greedy_ne", "exact"])
def test_solve_json_fields(example, capsys, algo):
    assert main(["solve", str(example), "--algo", algo, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert FIELDS <= set(out)
    assert set(out["assignment"]) == {"0", "1"}
    assert out["converged"] is True
    assert out["best_held"] == pytest.approx(out["utility"])  # converged: they agree


def test_a_solve_cut_short_reports_the_executed_and_the_held_utility():
    from swarm import solve
    from swarm.config import load_scenario
    from swarm.episode import snapshot_problem

    problem = snapshot_problem(load_scenario("default").scaled(40), 3, 20)
    for rounds in range(1, 6):
        res = solve(problem, "ks2", rounds=rounds)
        best = [h["best"] for h in res.history]
        assert best == sorted(best)  # the held best never falls from round to round
        assert res.best_held >= res.utility - 1e-12


def test_solve_ks_matches_exact_on_small_complete(example, capsys):
    main(["solve", str(example), "--algo", "ks", "--k", "2", "--json"])
    ks = json.loads(capsys.readouterr().out)
    main(["solve", str(example), "--algo", "exact", "--json"])
    ex = json.loads(capsys.readouterr().out)
    assert ks["utility"] == pytest.approx(ex["utility"])


def test_solve_human_summary_gives_the_assignment(example, capsys):
    assert main(["solve", str(example), "--algo", "exact", "--json"]) == 0
    want = json.loads(capsys.readouterr().out)["assignment"]
    assert main(["solve", str(example), "--algo", "exact"]) == 0
    out = capsys.readouterr().out
    assert "utility" in out
    said: dict[str, int] = {}  # robot id -> task id, from the lines the human reads
    for line in out.splitlines():
        line = line.strip()
        if line.startswith("task "):
            task = int(line.split()[1])
            said |= {r: task for r in line.split("robots ")[1].split(", ")}
        elif line.startswith("idle: robots "):
            said |= {r: -1 for r in line.removeprefix("idle: robots ").split(", ")}
    assert said == want


def test_check_prints_summary(example, capsys):
    assert main(["check", str(example)]) == 0
    out = capsys.readouterr().out
    assert "robots      2" in out and "probabilistic 1" in out and "1 edges" in out


@pytest.mark.parametrize("cmd", ["check", "solve"])
@pytest.mark.parametrize("name,edit,field", CASES, ids=[c[0] for c in CASES])
def test_malformed_file_one_line_error(tmp_path, capsys, cmd, name, edit, field):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(_broken(edit)))
    assert main([cmd, str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and field in err and "Traceback" not in err


def test_non_json_file(tmp_path, capsys):
    path = tmp_path / "bad.json"
    path.write_text("nope")
    assert main(["solve", str(path)]) == 2
    assert "not valid JSON" in capsys.readouterr().err


def test_bad_flags_exit_nonzero(example, capsys):
    with pytest.raises(SystemExit) as e:
        main(["solve", str(example), "--k", "0"])
    assert e.value.code == 2
    with pytest.raises(SystemExit):
        main(["solve", str(example), "--algo", "nope"])


def test_exact_refuses_large(tmp_path, capsys):
    robots = [{"id": i, "tasks": [0, 1, 2]} for i in range(12)]
    tasks = [{"id": t, "utility": {"kind": "size_table", "table": [0.0, 1.0]}} for t in range(3)]
    path = tmp_path / "big.json"
    path.write_text(json.dumps({"format": "coalition-problem/1", "robots": robots,
                                "tasks": tasks}))
    assert main(["solve", str(path), "--algo", "exact"]) == 2
    assert "exact solver refuses" in capsys.readouterr().err


def test_scenarios_lists_all(capsys):
    assert main(["scenarios", "--json"]) == 0
    names = {r["name"] for r in json.loads(capsys.readouterr().out)}
    assert names == {"default", "case1", "case2", "case3", "case4", "lab11"}


def test_swarm_ups_progress_line_says_step_rate_eta_agents_per_team_and_score():
    from swarm.commands.progress import progress_line

    line = progress_line(50, 200, 0.5, {"swat": 100, "scout": 19}, {"swat": 100, "scout": 20},
                         48, 49, 1)
    assert line.startswith("[#####---------------] step 50/200  0.50 steps/s  ETA 5m00s")
    assert "live swat 100/100 scout 19/20" in line
    assert line.endswith("score 48 (captures 49, taken 1)")
    assert "-- steps/s" in progress_line(1, 200, None, {}, {"swat": 3}, 0, 0, 0)


@pytest.mark.parametrize("text, why", [
    (None, "cannot read the inventory"),
    ('[ros2.robots.swat_99]\npose = "/x/pose"\n', "no robot named 'swat_99'"),
    ("[ros2\n", "not valid TOML"),
])
def test_swarm_up_refuses_a_bad_ros2_inventory_before_starting(tmp_path, capsys, text, why):
    inv = tmp_path / "inventory.toml"
    if text is not None:
        inv.write_text(text)
    args = ["up", "--plant", "ros2", "--inventory", str(inv), "--robots", "12", "--viewer",
            "none", "--run-dir", str(tmp_path / "run")]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert why in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "run" / "world_server.log").exists()  # nothing was started


def test_fleet_and_inventory_go_with_the_ros2_plant(capsys):
    assert main(["up", "--fleet", "fake", "--robots", "12"]) == 2
    assert "go with --plant ros2" in capsys.readouterr().err


def test_every_command_is_listed_once_and_registered_by_its_module():
    import argparse
    import importlib

    from swarm.commands import COMMANDS

    registered: dict[str, str] = {}
    for module in sorted({m for m, _ in COMMANDS.values()}):
        sub = argparse.ArgumentParser().add_subparsers()
        for name in importlib.import_module(f"swarm.commands.{module}").register(sub):
            assert name not in registered, name
            registered[name] = module
    assert registered == {name: m for name, (m, _) in COMMANDS.items()}


def test_swarm_help_lists_every_command_without_importing_one():
    code = ("import sys\nfrom swarm.cli import main\ntry:\n    main(['--help'])\n"
            "except SystemExit:\n    pass\n"
            "print(sorted(m for m in sys.modules if m.startswith('swarm.commands.')), "
            "'numpy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    from swarm.commands import COMMANDS

    assert out.splitlines()[-1] == "[] False"
    assert all(f"    {name}" in out for name in COMMANDS)


@pytest.mark.parametrize("args", [["solve", "{file}"], ["solve", "{file}", "--json"]])
def test_a_reader_that_goes_away_ends_the_command_quietly(example, args):
    """`swarm solve FILE | head -3`: the pipe's reader is gone before the command writes
    (its end is closed at once), so every write fails; the command ends with 0 and prints
    no traceback."""
    proc = subprocess.Popen([sys.executable, "-m", "swarm", *[a.format(file=example) for a in args]],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 0, err
    assert "Traceback" not in err and "BrokenPipe" not in err, err
