"""Recordings of a run: its trajectory (`trajectory.npz` in the run directory) and MCAP
files in rosbag2's layout, which Foxglove, `ros2 bag` and Rerun open (docs/hardware.md).

`Trajectory` holds, per step: every robot's pose and command, each defender's task, and
the score. The world server fills one as it runs and saves it with its summary;
`swarm export RUN_DIR -o run.mcap` turns it into MCAP, and `swarm up --mcap FILE` writes
the same MCAP while it runs (`McapRecorder`).

The MCAP file: profile "ros2", schemas in "ros2msg" (the .msg text with its dependencies),
messages in CDR (swarm.protocol.ros2, the bytes rmw_zenoh would carry). Topics, per robot
`<team>_<world id>` (the ROS 2 names of swarm.protocol.ros2.ros_robots):

- `/<robot>/pose`      geometry_msgs/msg/PoseStamped, frame "map", the step's end pose;
- `/<robot>/cmd_vel`   geometry_msgs/msg/Twist, what the robot was commanded in the step;
- `/<robot>/task`      std_msgs/msg/Int64, a defender's task id (-1 idle);
- `/swarm/captures`, `/swarm/taken`, `/swarm/score` std_msgs/msg/Int64, and
  `/swarm/utility` std_msgs/msg/Float64, once a step.

Log times are simulated time (ns since the episode's start) plus the run's start time.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from swarm.errors import SwarmError
from swarm.protocol import ros2

INT64, FLOAT64 = "std_msgs/msg/Int64", "std_msgs/msg/Float64"
SCORE_TOPICS = ("captures", "taken", "score")


@dataclass
class Trajectory:
    """A run step by step. names[i]: robot i's ROS 2 name; defenders come first."""

    names: list[str]
    defenders: int
    start_ns: int = 0  # wall time of step 0, ns since the epoch
    steps: list[int] = field(default_factory=list)
    time: list[float] = field(default_factory=list)  # simulated s at the step's end
    pose: list[np.ndarray] = field(default_factory=list)  # (N, 3) each
    cmd: list[np.ndarray] = field(default_factory=list)  # (N, 2) each
    tasks: list[np.ndarray] = field(default_factory=list)  # (D,) each
    score: list[tuple[int, int, int]] = field(default_factory=list)  # captures, taken, score
    utility: list[float] = field(default_factory=list)  # accumulated

    def add(self, step: int, t: float, pose: np.ndarray, cmd: np.ndarray, tasks: np.ndarray,
            captures: int, taken: int, score: int, utility: float) -> None:
        self.steps.append(step)
        self.time.append(t)
        self.pose.append(np.array(pose, dtype=float))
        self.cmd.append(np.array(cmd, dtype=float))
        self.tasks.append(np.array(tasks, dtype=np.int64))
        self.score.append((captures, taken, score))
        self.utility.append(utility)

    def save(self, path: str | Path) -> None:
        n = len(self.names)
        tmp = f"{path}.tmp.npz"
        np.savez_compressed(
            tmp, names=np.array(self.names), defenders=self.defenders, start_ns=self.start_ns,
            steps=np.array(self.steps, dtype=np.int64), time=np.array(self.time),
            pose=np.array(self.pose).reshape(-1, n, 3), cmd=np.array(self.cmd).reshape(-1, n, 2),
            tasks=np.array(self.tasks, dtype=np.int64).reshape(-1, self.defenders),
            score=np.array(self.score, dtype=np.int64).reshape(-1, 3),
            utility=np.array(self.utility))
        os.replace(tmp, path)

    @classmethod
    def load(cls, path: str | Path) -> Trajectory:
        try:
            with np.load(path, allow_pickle=False) as z:
                tr = cls([str(s) for s in z["names"]], int(z["defenders"]), int(z["start_ns"]))
                tr.steps = z["steps"].tolist()
                tr.time = z["time"].tolist()
                tr.pose, tr.cmd, tr.tasks = list(z["pose"]), list(z["cmd"]), list(z["tasks"])
                tr.score = [tuple(r) for r in z["score"].tolist()]
                tr.utility = z["utility"].tolist()
        except (OSError, KeyError, ValueError) as err:
            raise SwarmError(f"cannot read the trajectory {path}: {err}") from None
        return tr


class McapRecorder:
    """An MCAP file in rosbag2's layout, written step by step (close() finishes it)."""

    def __init__(self, path: str | Path, names: list[str], defenders: int,
                 start_ns: int = 0) -> None:
        try:
            from mcap.writer import CompressionType, Writer
        except ImportError:  # pragma: no cover - depends on the install
            raise SwarmError("MCAP needs the `ros` extra: pip install -e '.[ros]'") from None
        self.names, self.defenders, self.start_ns = names, defenders, start_ns
        self.path = Path(path)
        self._file = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        self._w = Writer(self._file, compression=CompressionType.ZSTD)
        self._w.start(profile="ros2", library="swarm-kscoal")
        self._chan: dict[str, int] = {}
        self._schema: dict[str, int] = {}
        self._seq = 0
        self.messages: dict[str, int] = {}  # topic -> messages written

    def _channel(self, topic: str, msgtype: str) -> int:
        ch = self._chan.get(topic)
        if ch is None:
            sid = self._schema.get(msgtype)
            if sid is None:
                text = ros2.msgdef(msgtype)
                sid = self._w.register_schema(msgtype, "ros2msg", text.encode())
                self._schema[msgtype] = sid
            ch = self._w.register_channel(topic, "cdr", sid)
            self._chan[topic] = ch
        return ch

    def _put(self, topic: str, msgtype: str, data: bytes, t_ns: int) -> None:
        self._seq += 1
        self._w.add_message(self._channel(topic, msgtype), log_time=t_ns, data=data,
                            publish_time=t_ns, sequence=self._seq)
        self.messages[topic] = self.messages.get(topic, 0) + 1

    def step(self, t: float, pose: np.ndarray, cmd: np.ndarray, tasks: np.ndarray,
             score: tuple[int, int, int], utility: float) -> None:
        sim_ns = round(t * 1e9)
        t_ns = self.start_ns + sim_ns
        for i, name in enumerate(self.names):
            x, y, yaw = (float(v) for v in pose[i])
            self._put(f"/{name}/pose", ros2.POSE_STAMPED,
                      ros2.encode_pose(ros2.POSE_STAMPED, x, y, yaw, sim_ns), t_ns)
            self._put(f"/{name}/cmd_vel", ros2.TWIST,
                      ros2.encode_twist(float(cmd[i, 0]), float(cmd[i, 1])), t_ns)
            if i < self.defenders:
                self._put(f"/{name}/task", INT64, _scalar(INT64, int(tasks[i])), t_ns)
        for topic, v in zip(SCORE_TOPICS, score):
            self._put(f"/swarm/{topic}", INT64, _scalar(INT64, int(v)), t_ns)
        self._put("/swarm/utility", FLOAT64, _scalar(FLOAT64, float(utility)), t_ns)

    def close(self) -> None:
        if not self._file.closed:
            self._w.finish()
            self._file.close()


def _scalar(msgtype: str, value: Any) -> bytes:
    return ros2.serialize(ros2.msg_class(msgtype)(data=value), msgtype)


def write_mcap(traj: Trajectory, path: str | Path) -> dict[str, int]:
    """The whole trajectory as one MCAP file; messages written per topic."""
    rec = McapRecorder(path, traj.names, traj.defenders, traj.start_ns)
    try:
        for i in range(len(traj.steps)):
            rec.step(traj.time[i], traj.pose[i], traj.cmd[i], traj.tasks[i],
                     traj.score[i], traj.utility[i])
    finally:
        rec.close()
    return rec.messages
