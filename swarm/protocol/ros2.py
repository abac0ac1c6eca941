"""ROS 2 on the wire, as rmw_zenoh speaks it, without a ROS install (docs/hardware.md).

One module holds the whole mapping, on `rosbags` and `xxhash` (the `ros` extra):

- messages: CDR with its 4-byte encapsulation header (`rosbags` serialises and parses
  them) and RIHS01 type hashes (REP 2011; `type_hash`);
- data keys: `<domain>/<topic without its leading slash>/<pkg>::msg::dds_::<Name>_/<hash>`,
  e.g. `0/chatter/std_msgs::msg::dds_::String_/RIHS01_df668c74...` (`topic_key`);
- the attachment every rmw_zenoh sample carries (subscribers drop samples without it):
  sequence number (int64 LE), source timestamp in ns (int64 LE), the GID length (one byte,
  16) and the 16-byte publisher GID, 33 bytes (`Attachment`);
- liveliness tokens, by which `ros2 node list` and `ros2 topic list` on a machine running
  rmw_zenoh see a node and its publishers and subscriptions (`node_token`,
  `endpoint_token`).

What comes in is checked here: a wrong type hash, a missing or short attachment, a
truncated CDR or a non-finite pose raises `RosInputError`, which its callers count as a
drop. Nothing here opens a socket: `swarm.transport.ros2` puts these bytes on Zenoh.

Poses are planar: (x, y, yaw) in the ROS frame (metres, radians), yaw from the quaternion
about z. Units and axes follow REP 103 (x forward, z up, angles counter-clockwise).
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np

from swarm.errors import SwarmError

TWIST = "geometry_msgs/msg/Twist"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"  # ros2_control's diff-drive on Jazzy
CMD_TYPES = {"twist": TWIST, "twist_stamped": TWIST_STAMPED}  # the inventory's cmd_vel_type
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
ODOMETRY = "nav_msgs/msg/Odometry"
POSE_COV_STAMPED = "geometry_msgs/msg/PoseWithCovarianceStamped"  # reset_pose
POSE_TYPES = {"pose": POSE_STAMPED, "odometry": ODOMETRY}  # the inventory's pose_type
# rmw_zenoh's QoS chunk of a liveliness token for the default profile (reliable, volatile,
# keep last 10): every field at its default but the depth
DEFAULT_QOS = "::,10:,:,:,,"
ATTACHMENT_SIZE = 33
GID_SIZE = 16


class RosInputError(SwarmError):
    """A ROS 2 sample that cannot be taken (wrong hash, no attachment, bad CDR, NaN)."""


@cache
def _store() -> Any:
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError:  # pragma: no cover - depends on the install
        raise SwarmError("ROS 2 support needs the `ros` extra: pip install -e '.[ros]'") \
            from None
    return get_typestore(Stores.ROS2_JAZZY)


def msg_class(msgtype: str) -> Any:
    try:
        return _store().types[msgtype]
    except KeyError:
        raise SwarmError(f"unknown ROS 2 message type {msgtype!r}") from None


@cache
def type_hash(msgtype: str) -> str:
    """The RIHS01 hash of a message type, e.g. "RIHS01_9c45bf16..." for Twist."""
    msg_class(msgtype)
    return str(_store().hash_rihs01(msgtype))


def msgdef(msgtype: str) -> str:
    """The .msg text of a type with its dependencies (rosbag2's and MCAP's "ros2msg")."""
    msg_class(msgtype)
    return str(_store().generate_msgdef(msgtype, ros_version=2)[0])


def dds_type(msgtype: str) -> str:
    """"geometry_msgs/msg/Twist" -> "geometry_msgs::msg::dds_::Twist_" (the key's type)."""
    pkg, kind, name = msgtype.split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


def check_topic(topic: str) -> str:
    """A fully qualified topic name ("/swat_3/cmd_vel"), or SwarmError."""
    parts = topic.split("/")
    if not topic.startswith("/") or len(topic) < 2 or any(
            not p or not all(c.isalnum() or c == "_" for c in p) or p[0].isdigit()
            for p in parts[1:]):
        raise SwarmError(f"bad ROS 2 topic name {topic!r}: want /name/name, letters, digits "
                         f"and _, no part starting with a digit")
    return topic


def topic_key(domain: int, topic: str, msgtype: str) -> str:
    """rmw_zenoh's data key of `topic` in `domain`."""
    return f"{int(domain)}/{check_topic(topic)[1:]}/{dds_type(msgtype)}/{type_hash(msgtype)}"


def topic_key_any_hash(domain: int, topic: str, msgtype: str) -> str:
    """The data key with any hash: a subscriber hears the samples of a wrong hash too and
    counts them, instead of never seeing them."""
    return f"{int(domain)}/{check_topic(topic)[1:]}/{dds_type(msgtype)}/*"


def hash_of_key(key: str) -> str:
    return key.rsplit("/", 1)[-1]


def mangle(name: str) -> str:
    """A name inside a liveliness token: "/" is "%" (the empty namespace is "%")."""
    return name.replace("/", "%") if name else "%"


def node_token(domain: int, zid: str, node_id: int, namespace: str, node: str) -> str:
    """The liveliness token of a node ("NN")."""
    return f"@ros2_lv/{int(domain)}/{zid}/{node_id}/{node_id}/NN/%/{mangle(namespace)}/{node}"


def endpoint_token(domain: int, zid: str, node_id: int, entity_id: int, kind: str,
                   namespace: str, node: str, topic: str, msgtype: str,
                   qos: str = DEFAULT_QOS) -> str:
    """The liveliness token of a publisher ("MP") or a subscription ("MS")."""
    if kind not in ("MP", "MS"):
        raise ValueError(f"endpoint kind must be MP or MS, got {kind!r}")
    return (f"@ros2_lv/{int(domain)}/{zid}/{node_id}/{entity_id}/{kind}/%/{mangle(namespace)}/"
            f"{node}/{mangle(check_topic(topic))}/{dds_type(msgtype)}/{type_hash(msgtype)}/{qos}")


def gid_of(token: str) -> bytes:
    """A publisher's 16-byte GID as rmw_zenoh makes it (`Entity::Entity` in its
    liveliness_utils.cpp): XXH3-128 of its liveliness token, the low 64 bits then the high,
    each little-endian (rmw_zenoh copies the two halves out of memory on little-endian
    hosts)."""
    import xxhash

    return xxhash.xxh3_128_intdigest(token.encode()).to_bytes(GID_SIZE, "little")


@dataclass(frozen=True)
class Attachment:
    """What rmw_zenoh attaches to every sample."""

    seq: int  # the publisher's sequence number, from 1
    stamp_ns: int  # source timestamp, ns since the epoch
    gid: bytes  # 16 bytes

    def encode(self) -> bytes:
        if len(self.gid) != GID_SIZE:
            raise ValueError(f"a GID has {GID_SIZE} bytes, got {len(self.gid)}")
        return struct.pack("<qqB16s", self.seq, self.stamp_ns, GID_SIZE, self.gid)

    @classmethod
    def decode(cls, data: bytes | None) -> Attachment:
        if data is None:
            raise RosInputError("no attachment")
        if len(data) != ATTACHMENT_SIZE:
            raise RosInputError(f"attachment of {len(data)} bytes, want {ATTACHMENT_SIZE}")
        seq, stamp, n, gid = struct.unpack("<qqB16s", data)
        if n != GID_SIZE:
            raise RosInputError(f"attachment GID length {n}, want {GID_SIZE}")
        return cls(seq, stamp, gid)


# ---------------------------------------------------------------- messages
def serialize(msg: Any, msgtype: str) -> bytes:
    return bytes(_store().serialize_cdr(msg, msgtype))


def deserialize(data: bytes, msgtype: str) -> Any:
    from rosbags.serde import SerdeError

    try:
        return _store().deserialize_cdr(data, msgtype)
    except (SerdeError, struct.error, IndexError, ValueError, OverflowError) as err:
        raise RosInputError(f"bad CDR for {msgtype}: {type(err).__name__}") from None


def _stamp(ns: int) -> Any:
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return msg_class("builtin_interfaces/msg/Time")(sec=sec, nanosec=nsec)


def _header(ns: int, frame: str) -> Any:
    return msg_class("std_msgs/msg/Header")(stamp=_stamp(ns), frame_id=frame)


def _pose(x: float, y: float, yaw: float) -> Any:
    store = _store().types
    return store["geometry_msgs/msg/Pose"](
        position=store["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0),
        orientation=store["geometry_msgs/msg/Quaternion"](
            x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0)))


def twist(v: float, omega: float) -> Any:
    """A planar Twist: linear.x = v (m/s), angular.z = omega (rad/s)."""
    vec = msg_class("geometry_msgs/msg/Vector3")
    return msg_class(TWIST)(linear=vec(x=float(v), y=0.0, z=0.0),
                            angular=vec(x=0.0, y=0.0, z=float(omega)))


def pose_message(msgtype: str, x: float, y: float, yaw: float, stamp_ns: int,
                 frame: str = "map", child: str = "base_link") -> Any:
    """A PoseStamped, an Odometry (zero twist, zero covariance) or a
    PoseWithCovarianceStamped of a planar pose."""
    header, pose = _header(stamp_ns, frame), _pose(x, y, yaw)
    types = _store().types
    if msgtype == POSE_STAMPED:
        return types[POSE_STAMPED](header=header, pose=pose)
    cov = types["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36))
    if msgtype == POSE_COV_STAMPED:
        return types[POSE_COV_STAMPED](header=header, pose=cov)
    if msgtype == ODOMETRY:
        tw = types["geometry_msgs/msg/TwistWithCovariance"](twist=twist(0.0, 0.0),
                                                           covariance=np.zeros(36))
        return types[ODOMETRY](header=header, child_frame_id=child, pose=cov, twist=tw)
    raise SwarmError(f"not a pose message type: {msgtype!r}")


def encode_twist(v: float, omega: float) -> bytes:
    return serialize(twist(v, omega), TWIST)


def decode_twist(data: bytes) -> tuple[float, float]:
    """(v, omega) of a CDR Twist; RosInputError when it is not one or is not finite."""
    return _planar(deserialize(data, TWIST))


def encode_command(msgtype: str, v: float, omega: float, stamp_ns: int = 0,
                   frame: str = "base_link") -> bytes:
    """A velocity command as `msgtype` (TWIST, or TWIST_STAMPED with `stamp_ns` and
    `frame` in its header)."""
    if msgtype == TWIST:
        return encode_twist(v, omega)
    if msgtype == TWIST_STAMPED:
        return serialize(msg_class(TWIST_STAMPED)(header=_header(stamp_ns, frame),
                                                  twist=twist(v, omega)), TWIST_STAMPED)
    raise SwarmError(f"not a velocity command type: {msgtype!r}")


def decode_command(data: bytes, msgtype: str) -> tuple[float, float]:
    """(v, omega) of a CDR Twist or TwistStamped; RosInputError when it is not one or is
    not finite."""
    if msgtype == TWIST_STAMPED:
        return _planar(deserialize(data, TWIST_STAMPED).twist)
    return decode_twist(data)


def _planar(m: Any) -> tuple[float, float]:
    v, w = float(m.linear.x), float(m.angular.z)
    if not (math.isfinite(v) and math.isfinite(w)):
        raise RosInputError("non-finite Twist")
    return v, w


def encode_pose(msgtype: str, x: float, y: float, yaw: float, stamp_ns: int) -> bytes:
    return serialize(pose_message(msgtype, x, y, yaw, stamp_ns), msgtype)


def decode_pose(data: bytes, msgtype: str) -> tuple[int, float, float, float]:
    """(stamp ns, x, y, yaw) of a CDR PoseStamped, Odometry or PoseWithCovarianceStamped;
    RosInputError when it is malformed, not finite, or its quaternion is degenerate."""
    m = deserialize(data, msgtype)
    pose = m.pose if msgtype == POSE_STAMPED else m.pose.pose
    p, q = pose.position, pose.orientation
    vals = (p.x, p.y, q.x, q.y, q.z, q.w)
    if not all(math.isfinite(float(v)) for v in vals):
        raise RosInputError("non-finite pose")
    norm = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)
    if norm < 1e-6:
        raise RosInputError("zero quaternion")
    if q.x == 0.0 and q.y == 0.0:  # a planar pose: the exact inverse of _pose, mostly
        yaw = 2.0 * math.atan2(q.z, q.w)
        if not -math.pi <= yaw < math.pi:
            yaw = (yaw + math.pi) % (2.0 * math.pi) - math.pi
    else:  # the yaw of a 3-D orientation (z-y-x Euler angles, REP 103)
        yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
    stamp = int(m.header.stamp.sec) * 1_000_000_000 + int(m.header.stamp.nanosec)
    return stamp, float(p.x), float(p.y), yaw


# ---------------------------------------------------------------- robots and topics
@dataclass(frozen=True)
class RosRobot:
    """One robot's ROS 2 side: its name (`<team>_<world id>`, the default namespace), the
    domain, its pose topic and type, its cmd_vel topic and type, and its reset_pose topic
    (where the world server puts a robot that re-enters: world_server.plant)."""

    robot: int  # world id
    name: str
    domain: int
    pose_topic: str
    pose_type: str  # POSE_STAMPED or ODOMETRY
    cmd_topic: str
    reset_topic: str
    cmd_type: str = TWIST  # TWIST or TWIST_STAMPED


def robot_name(team: str, robot: int) -> str:
    return f"{team}_{robot}"


def teams_of(n_swat: int, n_scout: int, n_target: int) -> dict[int, str]:
    """World id -> team of every robot of a run: SWAT, then SCOUT, then TARGET."""
    names = ["swat"] * n_swat + ["scout"] * n_scout + ["target"] * n_target
    return dict(enumerate(names))


def ros_robots(teams: dict[int, str], inventory: dict[str, Any] | None = None) -> list[RosRobot]:
    """Every robot's topics: world id -> team in `teams`, overridden by the inventory's
    `[ros2]` table (`domain`, `pose_type` = "pose" | "odometry", `cmd_vel_type` = "twist" |
    "twist_stamped") and its `[ros2.robots.<name>]` tables (`pose`, `pose_type`,
    `cmd_vel`, `cmd_vel_type`, `reset_pose`, `domain`)."""
    ros = dict((inventory or {}).get("ros2", {}))
    per = dict(ros.pop("robots", {}))
    unknown = set(ros) - {"domain", "pose_type", "cmd_vel_type"}
    if unknown:
        raise SwarmError(f"inventory [ros2]: unknown keys {sorted(unknown)}")
    domain = _domain(ros.get("domain", 0))
    kind = ros.get("pose_type", "pose")
    cmd_kind = ros.get("cmd_vel_type", "twist")
    names = {robot_name(t, r): r for r, t in teams.items()}
    stray = set(per) - set(names)
    if stray:
        raise SwarmError(f"inventory [ros2.robots]: no robot named {min(stray)!r} in this "
                         f"run (names are <team>_<world id>, e.g. swat_0)")
    out = []
    for r, team in sorted(teams.items()):
        name = robot_name(team, r)
        own = dict(per.get(name, {}))
        bad = set(own) - {"pose", "pose_type", "cmd_vel", "cmd_vel_type", "reset_pose",
                          "domain"}
        if bad:
            raise SwarmError(f"inventory [ros2.robots.{name}]: unknown keys {sorted(bad)}")
        k = own.get("pose_type", kind)
        if k not in POSE_TYPES:
            raise SwarmError(f"inventory: pose_type must be one of {sorted(POSE_TYPES)}, "
                             f"got {k!r} ({name})")
        c = own.get("cmd_vel_type", cmd_kind)
        if c not in CMD_TYPES:
            raise SwarmError(f"inventory: cmd_vel_type must be one of {sorted(CMD_TYPES)}, "
                             f"got {c!r} ({name})")
        default_pose = f"/{name}/" + ("odom" if k == "odometry" else "pose")
        dom = _domain(own["domain"]) if "domain" in own else domain
        out.append(RosRobot(r, name, dom, check_topic(own.get("pose", default_pose)),
                            POSE_TYPES[k], check_topic(own.get("cmd_vel", f"/{name}/cmd_vel")),
                            check_topic(own.get("reset_pose", f"/{name}/reset_pose")),
                            CMD_TYPES[c]))
    return out


def _domain(value: Any) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value <= 232:
        raise SwarmError(f"inventory [ros2]: domain must be an integer 0..232, got {value!r}")
    return value
