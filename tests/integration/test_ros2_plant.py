"""`swarm up --plant ros2`: the world server drives robots over rmw_zenoh's keys and takes
their poses back; `swarm fleet --fake` stands in for the robots. Real processes, a real
router on a free loopback port, real ROS 2 CDR, attachments and liveliness tokens.
"""
from __future__ import annotations

import math
import os
import signal
import subprocess
import threading
import time
from collections import Counter
from pathlib import Path

import pytest

from swarm.protocol import ros2
from tests.integration.procs import free_port, group_alive
from tests.integration.test_swarm_up import EXACT, ROBOTS, SWARM, Up, assert_none_late, sim_episode

pytest.importorskip("rosbags")
pytest.importorskip("mcap_ros2")

SEED, STEPS = 6, 100  # 12 robots, seed 6: 3 captures in 100 steps under KS2


def _mcap_counts(path: Path) -> tuple[Counter[str], dict[str, str]]:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        schemas = {c.topic: summary.schemas[c.schema_id].name
                   for c in summary.channels.values()}
        return Counter(ch.topic for _, ch, _ in reader.iter_messages()), schemas


@pytest.mark.timeout(300)
def test_the_fake_fleet_gives_the_captures_of_the_simulated_plant(up, tmp_path):
    common = ("--steps", str(STEPS), "--seed", str(SEED))
    want = sim_episode(SEED, STEPS)
    mcap = tmp_path / "live.mcap"
    ros = Up(tmp_path / "ros", *common, *EXACT, "--plant", "ros2", "--fleet", "fake",
             "--mcap", str(mcap))
    up.append(ros)
    got = ros.finish()
    assert_none_late(got)
    assert got["plant"] == "ros2"
    assert want["captures"] >= 3
    for key in ("captures", "taken", "score", "messages"):
        assert got["episode"][key] == want[key], key
    assert math.isclose(got["episode"]["utility"], want["utility"], rel_tol=1e-6)
    assert got["plant_drops"] == {} and got["plant_late"] == {}
    fleet_log = (ros.dir / "fleet.log").read_text()
    assert f"{ROBOTS * STEPS * 10} commands taken" in fleet_log  # physics_hz 10
    # the live recording: every robot's pose and command, each defender's task, the score
    counts, schemas = _mcap_counts(mcap)
    assert len(counts) == ROBOTS * 2 + 8 + 4 and set(counts.values()) == {STEPS}
    assert schemas["/target_11/pose"] == ros2.POSE_STAMPED
    # and `swarm export` makes the same file from the run directory
    out = subprocess.run([*SWARM, "export", str(ros.dir), "-o", str(tmp_path / "x.mcap")],
                         capture_output=True, text=True, timeout=120, check=False)
    assert out.returncode == 0, out.stderr
    assert _mcap_counts(tmp_path / "x.mcap")[0] == counts


def _inject(port: int, stop: threading.Event, sent: Counter[str], tokens: set[str]) -> None:
    """Bad samples on swat_1's pose topic, over and over, until `stop`; the ROS 2
    liveliness tokens seen on the way (what `ros2 topic list` would read) into `tokens`."""
    from swarm.transport.zenoh import client_session

    end = time.monotonic() + 60
    while True:
        try:
            session = client_session(f"tcp/127.0.0.1:{port}")
            break
        except Exception:  # noqa: BLE001 - the router is not up yet
            if time.monotonic() > end or stop.is_set():
                return
            time.sleep(0.2)
    key = ros2.topic_key(0, "/swat_1/pose", ros2.POSE_STAMPED)
    wrong = key.rsplit("/", 1)[0] + "/RIHS01_" + "0" * 64
    att = ros2.Attachment(1, 0, bytes(16)).encode()
    good = ros2.encode_pose(ros2.POSE_STAMPED, 50.0, 50.0, 0.0, 10**18)
    nan = ros2.encode_pose(ros2.POSE_STAMPED, math.nan, 50.0, 0.0, 10**18)
    try:
        while not stop.is_set():
            if sent["wrong_hash"] % 25 == 0:  # every half second or so
                for reply in session.liveliness().get("@ros2_lv/**", timeout=1.0):
                    if reply.ok is not None:
                        tokens.add(str(reply.ok.key_expr))
            for name, k, data, a in (("wrong_hash", wrong, good, att),
                                     ("no_attachment", key, good, None),
                                     ("bad_cdr", key, good[:30], att),
                                     ("non_finite", key, nan, att)):
                if a is None:
                    session.put(k, data)
                else:
                    session.put(k, data, attachment=a)
                sent[name] += 1
            time.sleep(0.02)
    finally:
        session.close()


@pytest.mark.timeout(300)
def test_bad_ros_input_is_dropped_and_counted_and_the_episode_goes_on(up, tmp_path):
    """A fleet of its own process, one robot on Odometry, its own topics and ROS domain
    (the inventory), and a stream of bad samples on another robot's pose topic."""
    inv = tmp_path / "inventory.toml"
    inv.write_text('[ros2]\ndomain = 0\n[ros2.robots.swat_0]\npose = "/ugv0/odom"\n'
                   'pose_type = "odometry"\ncmd_vel = "/ugv0/cmd_vel"\ndomain = 5\n')
    port = free_port()
    fleet = subprocess.Popen([*SWARM, "fleet", "--fake", "--connect", f"tcp/127.0.0.1:{port}",
                              "--robots", str(ROBOTS), "--inventory", str(inv)],
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                             start_new_session=True)
    stop, sent, tokens = threading.Event(), Counter(), set()
    injector = threading.Thread(target=_inject, args=(port, stop, sent, tokens), daemon=True)
    injector.start()
    try:
        run = Up(tmp_path / "ros", "--steps", "60", "--seed", str(SEED), "--pace", "15",
                 "--plant", "ros2", "--inventory", str(inv), port=port)
        up.append(run)
        got = run.finish()
    finally:
        stop.set()
        injector.join(timeout=10)
        if group_alive(fleet.pid):
            os.killpg(fleet.pid, signal.SIGTERM)
        fleet_out, _ = fleet.communicate(timeout=30)
    assert fleet.returncode == 0, fleet_out
    # every Twist reached the fleet, swat_0's on its own topic, and nothing was refused
    assert f"{ROBOTS * 60 * 10} commands taken, drops {{}}" in fleet_out, fleet_out
    drops = got["plant_drops"]
    for reason in ("wrong_hash", "no_attachment", "bad_cdr", "non_finite"):
        assert sent[reason] > 0 and drops.get(reason, 0) > 0, (reason, drops, sent)
    assert got["plant_late"] == {}
    # the nodes, publishers and subscriptions as rmw_zenoh announces them
    kinds = {(t.split("/")[5], t.split("/")[8], t.split("/")[9] if len(t.split("/")) > 9
              else "") for t in tokens}
    assert ("NN", "swarm_world_server", "") in kinds and ("NN", "swarm_fake_fleet", "") in kinds
    assert ("MP", "swarm_world_server", "%ugv0%cmd_vel") in kinds
    assert any(t.startswith("@ros2_lv/5/") and "%ugv0%cmd_vel" in t for t in tokens)
    assert ("MS", "swarm_world_server", "%ugv0%odom") in kinds
    assert ("MP", "swarm_fake_fleet", "%target_11%pose") in kinds
    assert ("MS", "swarm_fake_fleet", "%swat_1%reset_pose") in kinds
    want = sim_episode(SEED, 60)
    for key in ("captures", "taken", "score"):
        assert got["episode"][key] == want[key], key
    assert not group_alive(fleet.pid)


@pytest.mark.timeout(300)
def test_twist_stamped_commands_drive_the_fleet_as_twists_do(up, tmp_path):
    """`cmd_vel_type = "twist_stamped"` (ros2_control's diff-drive controller on Jazzy): the
    world server publishes TwistStamped on cmd_vel, the fleet takes them, the episode is
    the simulated plant's."""
    steps = 30
    common = ("--steps", str(steps), "--seed", str(SEED))
    want = sim_episode(SEED, steps)
    inv = tmp_path / "inventory.toml"
    inv.write_text('[ros2]\ncmd_vel_type = "twist_stamped"\n')
    ros = Up(tmp_path / "ros", *common, *EXACT, "--plant", "ros2", "--fleet", "fake",
             "--inventory", str(inv))
    up.append(ros)
    got = ros.finish()
    assert_none_late(got)
    for key in ("captures", "taken", "score", "messages"):
        assert got["episode"][key] == want[key], key
    assert got["plant_drops"] == {} and got["plant_late"] == {}
    assert f"{ROBOTS * steps * 10} commands taken" in (ros.dir / "fleet.log").read_text()
