"""The world server's options are declared once (world_server.options): `swarm up` hands
them to `python -m world_server` as a command line written from the fields, and the server's
parser reads back the very options."""
from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from swarm.commands import up_cmd
from swarm.commands.supervisor import RunPlan
from world_server.__main__ import parser
from world_server.options import ServerOptions


@pytest.mark.parametrize("opts", [
    ServerOptions(),
    ServerOptions(connect="tcp/10.0.0.2:7447", run="lab-1", scenario="case2", robots=40,
                  seed=3, steps=50, clock="realtime", radio="real", algo="greedy_ne", k=3,
                  between="hold", deadline=2.5, join_timeout=5.0, viewers=1, targets="agents", pace=1.5,
                  plant="ros2", inventory="inv.toml", summary="s.json", trajectory="t.npz",
                  mcap="run.mcap"),
])
def test_the_servers_parser_reads_back_the_options_argv_writes(opts):
    assert ServerOptions.of(parser().parse_args(opts.argv())) == opts


def test_swarm_up_gives_the_server_its_own_options_and_the_runs(tmp_path):
    p = argparse.ArgumentParser()
    up_cmd.register(p.add_subparsers())
    args = p.parse_args(["up", "--robots", "12", "--seed", "4", "--clock", "realtime", "--k",
                         "2", "--pace", "2", "--algo", "nac", "--deadline", "3",
                         "--between", "hold"])
    plan = RunPlan(cfg=None, robots=12, defenders=[], targets=[], run="up-1", run_dir=tmp_path,
                   rrd=tmp_path / "r.rrd", steps=30, summary=tmp_path / "summary.json")
    argv = up_cmd.world_argv(args, plan, "tcp/127.0.0.1:7500")
    assert argv[:2] == ["-m", "world_server"]
    got = ServerOptions.of(parser().parse_args(argv[2:]))
    assert got == ServerOptions(connect="tcp/127.0.0.1:7500", run="up-1", robots=12, seed=4,
                                steps=30, clock="realtime", algo="nac", k=2, between="hold",
                                deadline=3.0,
                                pace=2.0, viewers=1, targets="agents",
                                summary=str(tmp_path / "summary.json"),
                                trajectory=str(Path(tmp_path) / "trajectory.npz"))


@pytest.mark.parametrize("argv, why", [(["--deadline", "-1"], "must be a finite number >= 0.0"),
                                       (["--run", "bad run"], "run id 'bad run' contains ' '")])
def test_a_bad_value_is_a_one_line_error(capsys, argv, why):
    with pytest.raises(SystemExit):
        parser().parse_args(argv)
    err = capsys.readouterr().err
    assert why in err and "Traceback" not in err
