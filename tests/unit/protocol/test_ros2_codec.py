"""The ROS 2 codec (swarm.protocol.ros2) against published rmw_zenoh and ROS 2 facts."""
from __future__ import annotations

import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm.errors import SwarmError
from swarm.protocol import ros2

pytest.importorskip("rosbags")

# rmw_zenoh's design doc: the key of /chatter carrying std_msgs/msg/String in domain 0
STRING_KEY = ("0/chatter/std_msgs::msg::dds_::String_/"
              "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18")


def test_the_published_string_key_and_hash():
    assert ros2.topic_key(0, "/chatter", "std_msgs/msg/String") == STRING_KEY
    assert ros2.type_hash("std_msgs/msg/String") == STRING_KEY.rsplit("/", 1)[1]


def test_twist_bytes_are_the_cdr_encapsulation_and_six_doubles():
    data = ros2.encode_twist(1.0, 0.5)
    # CDR little endian (00 01), options 00 00, then linear (x y z), angular (x y z)
    assert data == bytes([0, 1, 0, 0]) + struct.pack("<6d", 1.0, 0, 0, 0, 0, 0.5)
    assert len(data) == 52
    assert ros2.decode_twist(data) == (1.0, 0.5)
    assert ros2.topic_key(3, "/swat_12/cmd_vel", ros2.TWIST) == (
        "3/swat_12/cmd_vel/geometry_msgs::msg::dds_::Twist_/"
        "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a")


def test_twist_stamped_bytes_key_and_hash_are_ros_2s():
    """ros2_control's diff-drive controller on Jazzy takes a TwistStamped on cmd_vel."""
    data = ros2.encode_command(ros2.TWIST_STAMPED, 1.0, 0.5, 1_700_000_000_123_456_789)
    # header: stamp (int32 sec, uint32 nanosec), frame_id (uint32 length with its NUL),
    # padding to the doubles' 8-byte alignment, then the twist's six doubles
    assert data == (bytes([0, 1, 0, 0]) + struct.pack("<iI", 1_700_000_000, 123_456_789)
                    + struct.pack("<I", 10) + b"base_link\0" + bytes(2)
                    + struct.pack("<6d", 1.0, 0, 0, 0, 0, 0.5))
    assert ros2.decode_command(data, ros2.TWIST_STAMPED) == (1.0, 0.5)
    assert ros2.decode_command(ros2.encode_command(ros2.TWIST, 2.0, -1.0), ros2.TWIST) == (
        2.0, -1.0)
    # the hash `ros2 topic info -v` shows for geometry_msgs/msg/TwistStamped on Jazzy
    assert ros2.topic_key(0, "/cmd_vel", ros2.TWIST_STAMPED) == (
        "0/cmd_vel/geometry_msgs::msg::dds_::TwistStamped_/"
        "RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64")
    with pytest.raises(ros2.RosInputError, match="non-finite"):
        ros2.decode_command(ros2.encode_command(ros2.TWIST_STAMPED, math.nan, 0.0),
                            ros2.TWIST_STAMPED)


@pytest.mark.parametrize("msgtype", [ros2.POSE_STAMPED, ros2.ODOMETRY, ros2.POSE_COV_STAMPED])
def test_planar_poses_round_trip(msgtype):
    for yaw in (0.0, 0.3, -3.0, math.pi / 2, -math.pi):
        data = ros2.encode_pose(msgtype, 12.5, -3.25, yaw, 1_700_000_000_123_456_789)
        stamp, x, y, back = ros2.decode_pose(data, msgtype)
        assert (stamp, x, y) == (1_700_000_000_123_456_789, 12.5, -3.25)
        assert abs(math.remainder(back - yaw, 2 * math.pi)) < 1e-15
        assert -math.pi <= back < math.pi


def test_a_nan_pose_or_a_zero_quaternion_is_refused():
    with pytest.raises(ros2.RosInputError, match="non-finite"):
        ros2.decode_pose(ros2.encode_pose(ros2.POSE_STAMPED, math.nan, 0, 0, 0),
                         ros2.POSE_STAMPED)
    msg = ros2.pose_message(ros2.POSE_STAMPED, 1, 2, 0, 0)
    msg.pose.orientation.w = 0.0
    with pytest.raises(ros2.RosInputError, match="quaternion"):
        ros2.decode_pose(ros2.serialize(msg, ros2.POSE_STAMPED), ros2.POSE_STAMPED)
    with pytest.raises(ros2.RosInputError, match="non-finite"):
        ros2.decode_twist(ros2.encode_twist(math.inf, 0.0))


def test_truncated_cdr_is_refused():
    data = ros2.encode_pose(ros2.ODOMETRY, 1, 2, 3, 4)
    for cut in (0, 3, 4, 20, len(data) // 2, len(data) - 1):
        with pytest.raises(ros2.RosInputError, match="bad CDR"):
            ros2.decode_pose(data[:cut], ros2.ODOMETRY)


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=800), st.sampled_from([ros2.POSE_STAMPED, ros2.ODOMETRY, ros2.TWIST]))
def test_random_bytes_raise_nothing_but_ros_input_error(data, msgtype):
    try:
        if msgtype == ros2.TWIST:
            ros2.decode_twist(data)
        else:
            ros2.decode_pose(data, msgtype)
    except ros2.RosInputError:
        pass


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 75), st.integers(0, 255)), min_size=1, max_size=6))
def test_corrupted_poses_raise_nothing_but_ros_input_error(edits):
    data = bytearray(ros2.encode_pose(ros2.POSE_STAMPED, 1.0, 2.0, 0.5, 7))
    for at, byte in edits:
        data[at % len(data)] = byte
    try:
        _, x, y, yaw = ros2.decode_pose(bytes(data), ros2.POSE_STAMPED)
    except ros2.RosInputError:
        return
    assert all(math.isfinite(v) for v in (x, y, yaw))


def test_the_attachment_is_33_bytes_seq_stamp_gid():
    gid = bytes(range(16))
    a = ros2.Attachment(7, 1_234_567_890, gid)
    data = a.encode()
    assert len(data) == 33
    assert data == struct.pack("<qq", 7, 1_234_567_890) + b"\x10" + gid
    assert ros2.Attachment.decode(data) == a
    for bad, why in ((None, "no attachment"), (data[:32], "33"),
                     (data[:16] + b"\x08" + gid, "GID length")):
        with pytest.raises(ros2.RosInputError, match=why):
            ros2.Attachment.decode(bad)


def test_liveliness_tokens_in_rmw_zenohs_format():
    assert ros2.node_token(0, "abcd", 0, "", "swarm_world_server") == \
        "@ros2_lv/0/abcd/0/0/NN/%/%/swarm_world_server"
    tok = ros2.endpoint_token(0, "abcd", 0, 11, "MP", "", "n1", "/swat_3/cmd_vel", ros2.TWIST)
    assert tok == ("@ros2_lv/0/abcd/0/11/MP/%/%/n1/%swat_3%cmd_vel/"
                   "geometry_msgs::msg::dds_::Twist_/" + ros2.type_hash(ros2.TWIST) +
                   "/::,10:,:,:,,")
    assert len(ros2.gid_of(tok)) == 16 and ros2.gid_of(tok) != ros2.gid_of(tok + "x")


def test_a_gid_is_xxh3_128_of_the_token_laid_out_as_rmw_zenoh_does():
    # rmw_zenoh's simplified_xxhash3.cpp is xxHash's XXH3-128 (seed 0), and Entity::Entity
    # copies its low 64 bits, then its high 64, out of memory (little-endian hosts). The
    # canonical XXH3-128 vectors of xxHash: "" -> 99aa06d3014798d8 6001c324468d497f,
    # "abc" -> 06b05ab6733a6185 78af5f94892f3950 (high, low).
    vectors = {"": (0x99AA06D3014798D8, 0x6001C324468D497F),
               "abc": (0x06B05AB6733A6185, 0x78AF5F94892F3950)}
    for token, (high, low) in vectors.items():
        assert ros2.gid_of(token) == low.to_bytes(8, "little") + high.to_bytes(8, "little")


def test_robot_topics_default_and_from_the_inventory():
    teams = ros2.teams_of(2, 1, 1)
    assert teams == {0: "swat", 1: "swat", 2: "scout", 3: "target"}
    default = ros2.ros_robots(teams)
    assert [(r.name, r.pose_topic, r.pose_type, r.cmd_topic) for r in default] == [
        ("swat_0", "/swat_0/pose", ros2.POSE_STAMPED, "/swat_0/cmd_vel"),
        ("swat_1", "/swat_1/pose", ros2.POSE_STAMPED, "/swat_1/cmd_vel"),
        ("scout_2", "/scout_2/pose", ros2.POSE_STAMPED, "/scout_2/cmd_vel"),
        ("target_3", "/target_3/pose", ros2.POSE_STAMPED, "/target_3/cmd_vel")]
    inv = {"ros2": {"domain": 7, "pose_type": "odometry",
                    "robots": {"swat_1": {"pose": "/ugv1/amcl_pose", "pose_type": "pose",
                                          "cmd_vel": "/ugv1/cmd_vel", "domain": 3}}}}
    got = {r.name: r for r in ros2.ros_robots(teams, inv)}
    assert got["swat_0"].pose_topic == "/swat_0/odom" and got["swat_0"].domain == 7
    assert got["swat_0"].pose_type == ros2.ODOMETRY
    assert (got["swat_1"].pose_topic, got["swat_1"].pose_type, got["swat_1"].cmd_topic) == (
        "/ugv1/amcl_pose", ros2.POSE_STAMPED, "/ugv1/cmd_vel")
    assert got["swat_1"].domain == 3 and got["scout_2"].domain == 7
    assert all(r.cmd_type == ros2.TWIST for r in got.values())  # the default
    inv = {"ros2": {"cmd_vel_type": "twist_stamped",
                    "robots": {"scout_2": {"cmd_vel_type": "twist"}}}}
    got = {r.name: r for r in ros2.ros_robots(teams, inv)}
    assert got["swat_0"].cmd_type == got["target_3"].cmd_type == ros2.TWIST_STAMPED
    assert got["scout_2"].cmd_type == ros2.TWIST


@pytest.mark.parametrize("inv, why", [
    ({"ros2": {"robots": {"swat_9": {}}}}, "no robot named 'swat_9'"),
    ({"ros2": {"robots": {"swat_0": {"speed": 1}}}}, "unknown keys"),
    ({"ros2": {"pose_type": "imu"}}, "pose_type"),
    ({"ros2": {"domain": 400}}, "domain"),
    ({"ros2": {"robots": {"swat_0": {"cmd_vel": "cmd vel"}}}}, "bad ROS 2 topic"),
    ({"ros2": {"colour": "red"}}, "unknown keys"),
    ({"ros2": {"cmd_vel_type": "twist_with_covariance"}}, "cmd_vel_type"),
])
def test_a_bad_inventory_is_one_clear_error(inv, why):
    with pytest.raises(SwarmError, match=why):
        ros2.ros_robots(ros2.teams_of(1, 0, 0), inv)


def test_the_shipped_inventorys_ros2_tables_are_valid():
    from pathlib import Path

    from swarm.config import load_inventory

    inv = load_inventory(Path(__file__).parents[3] / "deploy" / "inventory.toml")
    robots = ros2.ros_robots(ros2.teams_of(100, 20, 50), inv)
    assert len(robots) == 170 and robots[0].pose_type == ros2.ODOMETRY
    assert robots[0].cmd_topic == "/ugv00/cmd_vel" and robots[1].pose_topic == "/swat_1/pose"
