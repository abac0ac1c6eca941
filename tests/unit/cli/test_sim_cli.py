"""`swarm sim` and `swarm snapshot`: JSON output, seed ranges, one-line errors, exit codes."""
from __future__ import annotations

import json

import pytest

from swarm.cli import main
from swarm.config import load_scenario

SMALL = ["--robots", "24"]
TOTAL_KEYS = {"captures", "taken", "preserved", "score", "utility", "messages", "packets",
              "coord_wall_s"}


def sim_json(capsys, *extra: str) -> dict:
    assert main(["sim", *SMALL, "--steps", "10", "--json", *extra]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 1
    return json.loads(lines[0])


def test_sim_json_one_object_with_episodes_and_totals(capsys):
    out = sim_json(capsys)
    assert (out["scenario"], out["algo"], out["steps"]) == ("default", "ks2", 10)
    assert [e["seed"] for e in out["episodes"]] == [0]
    ep = out["episodes"][0]
    assert ep["steps"] == 10 and ep["score"] == ep["captures"] - ep["taken"]
    assert "score_trace" not in ep
    assert set(out["total"]) == TOTAL_KEYS
    assert all(out["total"][k] == ep[k] for k in TOTAL_KEYS)


def test_sim_seed_range_gives_one_episode_per_seed(capsys):
    out = sim_json(capsys, "--seeds", "0-1")
    assert [e["seed"] for e in out["episodes"]] == [0, 1]
    for key in ("captures", "taken", "score", "messages", "packets"):
        assert out["total"][key] == sum(e[key] for e in out["episodes"])
    assert out["total"]["utility"] == pytest.approx(sum(e["utility"] for e in out["episodes"]))


def test_sim_human_summary(capsys):
    assert main(["sim", *SMALL, "--steps", "5"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("seed 0: captures") and "episode finished" in out


@pytest.mark.parametrize("seeds", ["3-1", "x", "", "1-"])
def test_bad_seeds_exit_2(capsys, seeds):
    with pytest.raises(SystemExit) as e:
        main(["sim", *SMALL, "--steps", "1", "--seeds", seeds])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "--seeds" in err and "Traceback" not in err


def test_snapshot_writes_a_file_check_accepts(tmp_path, capsys):
    path = tmp_path / "snap.json"
    assert main(["snapshot", *SMALL, "--step", "5", "-o", str(path)]) == 0
    assert path.exists() and "wrote" in capsys.readouterr().out
    assert main(["check", str(path)]) == 0
    cfg = load_scenario("default").scaled(24)
    assert f"robots      {cfg.swat.count + cfg.scout.count}" in capsys.readouterr().out


def test_snapshot_past_the_episode_one_line_exit_2(tmp_path, capsys):
    path = tmp_path / "snap.json"
    assert main(["snapshot", *SMALL, "--step", "200", "-o", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--step 200" in err and "Traceback" not in err
    assert not path.exists()


@pytest.mark.parametrize("cmd", [["sim", "--steps", "1"], ["snapshot", "-o", "snap.json"]])
def test_unknown_scenario_one_line_exit_2(tmp_path, monkeypatch, capsys, cmd):
    monkeypatch.chdir(tmp_path)
    assert main([cmd[0], "--scenario", "nope", *cmd[1:]]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "unknown scenario 'nope'" in err
    assert "Traceback" not in err


def test_sim_digest_is_the_reference_episodes_and_changes_with_the_episode(capsys):
    from swarm.bench.processors import QUICK_REFERENCE, reference_episode

    r = QUICK_REFERENCE
    ref = reference_episode(quick=True)
    for algo in r["algos"]:  # one digest per method, as a results file carries them
        args = ["sim", "--algo", algo, "--seeds", str(r["seed"]), "--steps", str(r["steps"]),
                "--robots", str(r["robots"]), "--digest"]
        assert main(args) == 0
        line = capsys.readouterr().out.strip()
        assert line.split()[0] == ref["digests"][algo]
    assert main([*args[:4], str(r["seed"] + 1), *args[5:]]) == 0  # another seed
    assert capsys.readouterr().out.split()[0] != line.split()[0]


@pytest.mark.parametrize("args", [["sim", "--algo", "ks2", "--k", "4", "--robots", "12"],
                                  ["sim", "--algo", "greedy_ne", "--k", "2", "--robots", "12"],
                                  ["solve", "examples/problems/three_robots.json", "--algo",
                                   "random_k", "--k", "3"]])
def test_a_k_the_algorithm_would_not_use_is_refused_in_one_line(args, capsys):
    from pathlib import Path

    args = [str(Path(__file__).parents[3] / a) if a.endswith(".json") else a for a in args]
    assert main([*args, "--steps", "2"] if args[0] == "sim" else args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "does not apply to" in err and "ks, nac, nack" in err


def test_a_k_that_means_something_is_used(capsys):
    outs = []
    for k in ("1", "3"):
        assert main(["sim", "--algo", "ks", "--k", k, "--robots", "24", "--steps", "12",
                     "--json"]) == 0
        outs.append(json.loads(capsys.readouterr().out)["episodes"][0]["messages"])
    assert outs[0] != outs[1]  # longer chains send more
