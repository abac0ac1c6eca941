"""The ROS 2 plant: real robots (or a simulator standing in for them) move the bodies.

With `--plant ros2` the world server no longer integrates the motion. At each physics
sub-step of h seconds (`World.step`) it sends every robot its command as a Twist on its
`cmd_vel` topic and takes the robot's pose back from its pose topic (PoseStamped or
Odometry, per robot, from the inventory: swarm.protocol.ros2.ros_robots). What only the
world server can do stays here: the team's knowledge, the score (captures and takes
judged from these poses), the clock.

Two ways to keep time, from the world server's clock:

- lockstep: a stepped simulator (the fake fleet, `swarm fleet --fake`) answers each Twist
  with the pose h seconds on, stamped with simulated time; the plant waits for every
  robot's newer pose (or its deadline: then the robot keeps its last pose and is counted
  late). One seed then gives one episode.
- realtime: the robots run on their own clocks. The world server's realtime clock paces
  the steps (one each dt of wall time); the plant sends each sub-step's Twists at once and
  takes the newest pose of each robot, so a robot holds the step's last command until the
  next step (a controller at 1 / dt).

Placing a robot (`place`): a captured TARGET re-enters at the boundary. The plant sends the
pose on the robot's `reset_pose` topic (PoseWithCovarianceStamped): a simulator puts the
robot there; a real TARGET's driver should drive it there. Until the robot reports a pose
within `PLACED_TOLERANCE` of it, it is in transit: no Twist goes to it and the world keeps
the placed pose. The default topic is not `initialpose`, so a real robot's localisation is
never reset by the swarm. At the start, lockstep places every robot at the world's
initial poses and waits for them there; realtime sends the same placements (a simulator
takes them, a real robot's driver need not listen) and adopts the poses the robots
report.

Bad input (wrong type hash, no attachment, truncated CDR, NaN poses, an unknown topic) is
dropped and counted by reason in `drops` (the summary's `plant_drops`).
"""
from __future__ import annotations

import logging
import threading
import time
from typing import Any

import numpy as np

from swarm import numerics as nm
from swarm.errors import SwarmError
from swarm.protocol import ros2
from swarm.transport.ros2 import RosNode

log = logging.getLogger("world_server")
PLACED_TOLERANCE = 1.0  # metres: a placed robot is back in play once it reports this close
NS = 1_000_000_000


class Ros2Plant:
    """The bodies of `robots` (swarm.protocol.ros2.RosRobot, one per world id 0..N-1)."""

    def __init__(self, session: Any, robots: list[ros2.RosRobot], *, lockstep: bool,
                 deadline: float = 10.0) -> None:
        if [r.robot for r in robots] != list(range(len(robots))):
            raise SwarmError("the ROS 2 plant needs every robot of the run, world ids 0..N-1")
        self.robots, self.lockstep, self.deadline = robots, lockstep, deadline
        domain = robots[0].domain if robots else 0
        self.node = RosNode(session, "swarm_world_server", domain)
        n = len(robots)
        self._cv = threading.Condition()
        self._pose = np.full((n, 3), np.nan)  # newest reported pose per robot
        # its stamp: ns of simulated time (lockstep), its arrival number (realtime)
        self._stamp = np.full(n, -1, dtype=np.int64)
        self._taken = np.full(n, -1, dtype=np.int64)  # stamp of the pose last used
        # robot -> (the pose it was placed at, the placement's stamp)
        self._transit: dict[int, tuple[np.ndarray, int]] = {}
        self.late: dict[int, int] = {}  # robot -> sub-steps it did not answer in time
        # lockstep: robots that missed the last sub-step, not waited for until they answer
        # again (a dead robot costs one deadline, not one a sub-step)
        self._stale: set[int] = set()
        self.t_ns = 0  # simulated time of the sub-step about to run
        self._arrivals = 0  # realtime: poses heard, the order that stands for stamps
        self._cmd = [self.node.publisher(r.cmd_topic, r.cmd_type, r.domain) for r in robots]
        self._reset = [self.node.publisher(r.reset_topic, ros2.POSE_COV_STAMPED, r.domain)
                       for r in robots]
        for r in robots:
            self.node.subscribe(r.pose_topic, r.pose_type, self._heard(r.robot, r.pose_type),
                                r.domain)

    @property
    def drops(self) -> dict[str, int]:
        return self.node.drops.as_dict()

    def _heard(self, robot: int, msgtype: str) -> Any:
        def heard(cdr: bytes, att: ros2.Attachment) -> None:
            stamp, x, y, yaw = ros2.decode_pose(cdr, msgtype)  # RosInputError: counted
            with self._cv:
                if not self.lockstep:
                    # a robot's clock may step back (NTP): order of arrival, not stamps
                    self._arrivals += 1
                    stamp = self._arrivals
                elif stamp < self._stamp[robot]:
                    self.node.drop("old_pose")
                    return
                self._pose[robot] = (x, y, yaw)
                self._stamp[robot] = stamp
                self._cv.notify_all()
        return heard

    # ------------------------------------------------------------------ start
    def start(self, world: Any, timeout: float) -> None:
        """Lockstep: every robot placed at the world's initial pose, and its answer
        awaited. Realtime: the placements sent, and the world takes the robots' first
        reported poses (SwarmError when a robot reports none within `timeout`)."""
        n = len(self.robots)
        every = np.arange(n)
        if self.lockstep:
            self.t_ns = round(world.time * NS)
            self.place(every, world.pose, timeout=timeout)
            missing = [int(r) for r in every if int(r) in self._transit]
        else:  # a simulator puts them there; real robots report where they are
            stamp = time.time_ns()
            for r in every.tolist():
                self._send_reset(r, world.pose[r], stamp)
            self._wait(lambda: bool((self._stamp >= 0).all()), timeout)
            missing = [int(r) for r in every if self._stamp[r] < 0]
            with self._cv:
                got = self._stamp >= 0
                world.pose[got] = self._pose[got]
                self._taken[got] = self._stamp[got]
        if missing:
            raise SwarmError(f"the ROS 2 plant: no pose from {len(missing)} of {n} robots "
                             f"within {timeout:.0f} s (first: {self.robots[missing[0]].name} "
                             f"on {self.robots[missing[0]].pose_topic}); is the fleet up?")
        log.info("ROS 2 plant: %d robots reporting (%s)", n,
                 "placed" if self.lockstep else "poses adopted")

    # ------------------------------------------------------------------ the Plant protocol
    def move(self, pose: np.ndarray, cmd: np.ndarray, h: float) -> np.ndarray:
        h_ns = round(h * NS)
        stamp = self.t_ns if self.lockstep else time.time_ns()
        for r in range(len(self.robots)):
            if r not in self._transit:
                rb = self.robots[r]
                self._cmd[r].publish(ros2.encode_command(rb.cmd_type, cmd[r, 0], cmd[r, 1],
                                                         stamp), stamp)
        self.t_ns += h_ns
        if self.lockstep:
            want = [r for r in range(len(self.robots))
                    if r not in self._transit and r not in self._stale]
            self._wait(lambda: all(self._stamp[r] > self._taken[r] for r in want),
                       self.deadline)
        return self._read(pose)

    def place(self, robots: np.ndarray, poses: np.ndarray, timeout: float | None = None) -> None:
        stamp = self.t_ns if self.lockstep else time.time_ns()
        for r, p in zip(np.asarray(robots).tolist(), np.asarray(poses)):
            self._transit[r] = (np.array(p[:3], dtype=float), stamp)
            self._send_reset(r, p, stamp)
        if self.lockstep:  # a stepped simulator answers at once; wait for it
            placed = list(self._transit)
            self._wait(lambda: all(self._arrived(r) for r in placed),
                       self.deadline if timeout is None else timeout)
            self._read(None)

    # ------------------------------------------------------------------ helpers
    def _send_reset(self, r: int, p: np.ndarray, stamp: int) -> None:
        self._reset[r].publish(ros2.encode_pose(ros2.POSE_COV_STAMPED, p[0], p[1], p[2],
                                                stamp), stamp)

    def _arrived(self, r: int) -> bool:
        """A placed robot reports a pose near its place (lockstep: stamped at the placement
        or later; realtime compares no stamps, the robots' clocks are their own)."""
        p, stamp = self._transit[r]
        if self.lockstep and self._stamp[r] < stamp:
            return False
        return bool(self._stamp[r] >= 0
                    and nm.norm2(self._pose[r, :2] - p[:2]) <= PLACED_TOLERANCE)

    def _wait(self, done: Any, timeout: float) -> bool:
        end = time.monotonic() + timeout
        with self._cv:
            while not done():
                left = end - time.monotonic()
                if left <= 0:
                    return False
                self._cv.wait(left)
        return True

    def _read(self, pose: np.ndarray | None) -> np.ndarray:
        """The poses to use now: each robot's newest report; the placed pose while in
        transit; the previous pose (counted late, lockstep) when nothing newer came."""
        out = None if pose is None else pose.copy()
        with self._cv:
            arrived = set()
            for r in list(self._transit):
                if self._arrived(r):  # in play again, from the pose it reports
                    del self._transit[r]
                    arrived.add(r)
                    self._taken[r] = self._stamp[r]
                    self._stale.discard(r)
                    if out is not None:
                        out[r] = self._pose[r]
            for r in range(len(self.robots)):
                if r in arrived:
                    continue
                if r in self._transit:
                    if out is not None:
                        out[r] = self._transit[r][0]
                    continue
                fresh = self._stamp[r] > self._taken[r]
                if fresh:
                    self._taken[r] = self._stamp[r]
                    self._stale.discard(r)
                    if out is not None:
                        out[r] = self._pose[r]
                elif self.lockstep and out is not None:
                    self.late[r] = self.late.get(r, 0) + 1
                    if r not in self._stale:
                        log.warning("ROS 2 plant: no pose from %s within %.1f s; it keeps "
                                    "its last pose", self.robots[r].name, self.deadline)
                    self._stale.add(r)
        return out if out is not None else np.empty((0, 3))

    def close(self) -> None:
        self.node.close()
