"""Run recordings: the trajectory file and its MCAP export, read back with `mcap` and
`mcap-ros2-support` (what Foxglove and `ros2 bag` read)."""
from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from swarm.protocol.bag import McapRecorder, Trajectory, write_mcap

pytest.importorskip("mcap_ros2")


def _trajectory(steps: int = 5) -> Trajectory:
    names = ["swat_0", "swat_1", "scout_2", "target_3"]
    tr = Trajectory(names, defenders=3, start_ns=1_700_000_000_000_000_000)
    rng = np.random.default_rng(1)
    for s in range(steps):
        tr.add(s, s + 1.0, rng.uniform(0, 100, (4, 3)), rng.uniform(-1, 1, (4, 2)),
               np.array([s, -1, 2]), s // 2, s // 3, s // 2 - s // 3, 1.5 * s)
    return tr


def test_a_trajectory_survives_save_and_load(tmp_path):
    tr = _trajectory()
    tr.save(tmp_path / "t.npz")
    back = Trajectory.load(tmp_path / "t.npz")
    assert back.names == tr.names and back.defenders == 3 and back.start_ns == tr.start_ns
    assert back.steps == tr.steps and back.score == tr.score and back.utility == tr.utility
    for a, b in zip(tr.pose + tr.cmd + tr.tasks, back.pose + back.cmd + back.tasks):
        assert np.array_equal(a, b)


def test_the_mcap_file_has_ros2_schemas_topics_and_counts(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    tr = _trajectory(steps=5)
    written = write_mcap(tr, tmp_path / "run.mcap")
    with open(tmp_path / "run.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        schema_of = {c.topic: summary.schemas[c.schema_id].name
                     for c in summary.channels.values()}
        encodings = {summary.schemas[c.schema_id].encoding for c in summary.channels.values()}
        counts: Counter[str] = Counter()
        first: dict[str, object] = {}
        for _, channel, message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] += 1
            first.setdefault(channel.topic, (message.log_time, decoded))
    assert encodings == {"ros2msg"}
    assert schema_of["/swat_0/pose"] == "geometry_msgs/msg/PoseStamped"
    assert schema_of["/target_3/cmd_vel"] == "geometry_msgs/msg/Twist"
    assert schema_of["/scout_2/task"] == "std_msgs/msg/Int64"
    assert "/target_3/task" not in schema_of  # TARGETs have no task
    assert schema_of["/swarm/utility"] == "std_msgs/msg/Float64"
    assert {schema_of[f"/swarm/{t}"] for t in ("captures", "taken", "score")} == {
        "std_msgs/msg/Int64"}
    assert len(counts) == 4 * 2 + 3 + 4 and set(counts.values()) == {5}
    assert dict(counts) == written
    t0, pose = first["/swat_1/pose"]
    assert t0 == tr.start_ns + 1_000_000_000  # the first step ends at 1 s
    assert pose.header.frame_id == "map"
    assert (pose.pose.position.x, pose.pose.position.y) == tuple(tr.pose[0][1, :2])
    _, twist = first["/swat_1/cmd_vel"]
    assert (twist.linear.x, twist.angular.z) == tuple(tr.cmd[0][1])
    assert first["/scout_2/task"][1].data == 2


def test_the_recorder_streams_and_close_finishes_the_file(tmp_path):
    from mcap.reader import make_reader

    rec = McapRecorder(tmp_path / "live.mcap", ["swat_0"], 1)
    rec.step(1.0, np.zeros((1, 3)), np.zeros((1, 2)), np.array([-1]), (0, 0, 0), 0.0)
    rec.close()
    rec.close()  # twice is harmless
    with open(tmp_path / "live.mcap", "rb") as f:
        assert sum(1 for _ in make_reader(f).iter_messages()) == 7
