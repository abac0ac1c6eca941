"""`swarm fleet --fake`: a stand-in for a fleet of real robots, in the spirit of a robot
driver (docs/hardware.md).

Per robot it subscribes to `cmd_vel` (geometry_msgs/msg/Twist), integrates a unicycle, and
publishes the robot's pose (PoseStamped or Odometry, as the inventory says) in rmw_zenoh's
format, with the attachment and liveliness tokens a ROS 2 node has. It also honours the
swarm's `reset_pose` topic (PoseWithCovarianceStamped): the robot is put there, as a
simulator can and a real robot cannot (a captured TARGET re-entering).

- `--clock lockstep` (a stepped simulator): each Twist moves its robot `--step` seconds
  (default: the scenario's physics sub-step, dt / physics_hz) and is answered with the
  pose, stamped with the fleet's simulated time. One seed gives the captures of
  `--plant sim` (tests/integration/test_ros2_plant.py; the poses agree to about 1e-5 m,
  the headings passing through quaternions).
- `--clock realtime`: every robot moves on the wall clock at `--rate` Hz under its newest
  command, poses stamped with wall time.

`--noise M` adds Gaussian noise of M metres (and M / 10 rad) to the published poses (the
motion itself stays exact); `--latency S` delays every pose by S seconds.
"""
from __future__ import annotations

import argparse
import functools
import heapq
import logging
import queue
import signal
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from swarm.config import DENSITIES, DENSITY_HELP, load_inventory, load_scenario
from swarm.errors import SwarmError
from swarm.protocol import ros2
from swarm.world.kinematics import unicycle_step

log = logging.getLogger("fleet")
NS = 1_000_000_000


class FakeFleet:
    """The robots of `robots` (swarm.protocol.ros2.RosRobot) on a Zenoh session."""

    def __init__(self, session: Any, robots: list[ros2.RosRobot], *, size: float,
                 step: float, lockstep: bool, noise: float = 0.0, latency: float = 0.0,
                 rate: float = 50.0, seed: int = 0) -> None:
        if step <= 0 or rate <= 0 or noise < 0 or latency < 0:
            raise SwarmError("--step and --rate must be > 0, --noise and --latency >= 0")
        self.robots, self.size, self.lockstep = robots, size, lockstep
        self.step_ns = round(step * NS)
        self.noise, self.latency, self.period = noise, latency, 1.0 / rate
        self.rng = np.random.default_rng(seed)
        n = len(robots)
        self.pose = np.zeros((n, 3))
        self.cmd = np.zeros((n, 2))
        self.stamp = np.zeros(n, dtype=np.int64)  # simulated time per robot, ns (lockstep)
        self.placed = np.zeros(n, dtype=bool)  # has a pose: placed, or moving since
        self.commands = 0
        self._inbox: queue.Queue[tuple[str, int, Any]] = queue.Queue()
        self._due: list[tuple[float, int, int, bytes, int]] = []  # latency heap
        self._n = 0
        from swarm.transport.ros2 import RosNode  # (zenoh: not at `swarm --help`)

        self.node = RosNode(session, "swarm_fake_fleet", robots[0].domain if robots else 0)
        self._pose_pub = [self.node.publisher(r.pose_topic, r.pose_type, r.domain)
                          for r in robots]
        for i, r in enumerate(robots):
            self.node.subscribe(r.cmd_topic, r.cmd_type,
                                self._on(i, "cmd", functools.partial(ros2.decode_command,
                                                                     msgtype=r.cmd_type)),
                                r.domain)
            self.node.subscribe(r.reset_topic, ros2.POSE_COV_STAMPED,
                                self._on(i, "reset", lambda b: ros2.decode_pose(
                                    b, ros2.POSE_COV_STAMPED)), r.domain)

    def _on(self, i: int, kind: str, decode: Callable[[bytes], Any]) -> Any:
        def heard(cdr: bytes, att: ros2.Attachment) -> None:
            self._inbox.put((kind, i, decode(cdr)))  # RosInputError: counted by the node
        return heard

    # ------------------------------------------------------------------ the loop
    def run(self, stop: threading.Event) -> None:
        next_tick = time.monotonic()
        while not stop.is_set():
            wait = self.period
            if self._due:
                wait = min(wait, self._due[0][0] - time.monotonic())
            if not self.lockstep:
                wait = min(wait, next_tick - time.monotonic())
            try:
                kind, i, value = self._inbox.get(timeout=max(wait, 0.0))
                self._handle(kind, i, value)
            except queue.Empty:
                pass
            now = time.monotonic()
            if not self.lockstep and now >= next_tick:
                self._tick(self.period)
                next_tick += self.period
                if next_tick < now:  # fell behind: do not try to catch up
                    next_tick = now + self.period
            self._flush(now)

    def _handle(self, kind: str, i: int, value: Any) -> None:
        if kind == "reset":
            stamp, x, y, yaw = value
            self.pose[i] = (x, y, yaw)
            self.stamp[i] = stamp
            self.placed[i] = True
            self._publish(i, stamp)
            return
        self.cmd[i] = value
        self.commands += 1
        if self.lockstep and self.placed[i]:  # one Twist: one sub-step of this robot
            self.pose[i] = unicycle_step(self.pose[i:i + 1], self.cmd[i:i + 1],
                                         self.step_ns / NS, self.size)[0]
            self.stamp[i] += self.step_ns
            self._publish(i, int(self.stamp[i]))

    def _tick(self, dt: float) -> None:
        """Realtime: every placed robot moves dt seconds under its newest command."""
        live = self.placed
        if live.any():
            self.pose[live] = unicycle_step(self.pose[live], self.cmd[live], dt, self.size)
        now = time.time_ns()
        for i in np.flatnonzero(live).tolist():
            self._publish(i, now)

    def _publish(self, i: int, stamp: int) -> None:
        x, y, yaw = self.pose[i]
        if self.noise > 0:
            dx, dy, dyaw = self.rng.normal(0.0, 1.0, 3) * (self.noise, self.noise,
                                                          self.noise / 10)
            x, y, yaw = x + dx, y + dy, yaw + dyaw
        data = ros2.encode_pose(self.robots[i].pose_type, x, y, yaw, stamp)
        self._n += 1
        heapq.heappush(self._due, (time.monotonic() + self.latency, self._n, i, data, stamp))
        self._flush(time.monotonic())

    def _flush(self, now: float) -> None:
        while self._due and self._due[0][0] <= now:
            _, _, i, data, stamp = heapq.heappop(self._due)
            self._pose_pub[i].publish(data, stamp if self.lockstep else None)

    def close(self) -> None:
        self.node.close()


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="swarm fleet", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(p)
    return p


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--fake", action="store_true", required=True,
                   help="simulated robots (the only fleet this command drives)")
    p.add_argument("--connect", default="tcp/127.0.0.1:7447", help="the Zenoh router")
    p.add_argument("--scenario", default="default", help="its team sizes and workspace")
    p.add_argument("--robots", type=int, default=None, help="scale the scenario's teams")
    p.add_argument("--density", choices=DENSITIES, default="fixed", help=DENSITY_HELP)
    p.add_argument("--inventory", default=None, help="the robots' [ros2] topics (TOML)")
    p.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep",
                   help="the run's clock: poses answer each command (lockstep), or go out "
                        "at --rate (realtime)")
    p.add_argument("--step", type=float, default=None,
                   help="lockstep: seconds a Twist moves its robot (default dt / physics_hz)")
    p.add_argument("--rate", type=float, default=50.0, help="realtime: poses per second")
    p.add_argument("--noise", type=float, default=0.0,
                   help="std of the published position, metres (heading: a tenth, radians)")
    p.add_argument("--latency", type=float, default=0.0, help="seconds before a pose goes out")
    p.add_argument("--seed", type=int, default=0, help="the noise's seed")
    p.add_argument("--connect-timeout", type=float, default=30.0,
                   help="seconds to keep trying the router")


def connect(endpoint: str, timeout: float) -> Any:
    """A client session, retried until the router answers (it may start after us)."""
    from swarm.transport.zenoh import client_session

    end = time.monotonic() + timeout
    while True:
        try:
            return client_session(endpoint)
        except SwarmError:
            if time.monotonic() >= end:
                raise
            time.sleep(0.5)


def main(argv: list[str] | None = None) -> int:
    from swarm.launch import leave_with_supervisor

    leave_with_supervisor()
    args = parser().parse_args(argv)
    return run(args)


def run(args: argparse.Namespace) -> int:
    logging.basicConfig(level=logging.INFO, format="fleet: %(message)s")
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        cfg = load_scenario(args.scenario)
        if args.robots is not None:
            cfg = cfg.scaled(args.robots, args.density)
        teams = ros2.teams_of(cfg.swat.count, cfg.scout.count, cfg.target.count)
        robots = ros2.ros_robots(teams, load_inventory(args.inventory) if args.inventory
                                 else None)
        step = args.step if args.step is not None else cfg.world.dt / cfg.world.physics_hz
        session = connect(args.connect, args.connect_timeout)
    except SwarmError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    fleet: FakeFleet | None = None
    try:
        fleet = FakeFleet(session, robots, size=cfg.world.size, step=step,
                          lockstep=args.clock == "lockstep", noise=args.noise,
                          latency=args.latency, rate=args.rate, seed=args.seed)
        log.info("%d fake robots on %s (%s clock); topics like %s and %s", len(robots),
                 args.connect, args.clock, robots[0].cmd_topic, robots[0].pose_topic)
        fleet.run(stop)
    except SwarmError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        pass
    finally:
        if fleet is not None:
            log.info("stopping; %d commands taken, drops %s", fleet.commands,
                     fleet.node.drops.as_dict())
        session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
