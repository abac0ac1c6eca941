"""TARGET robots as processes (`--targets agents`): the world server's side of them.

Robot d + k (d defenders) plays slot k of the world's targets for the whole episode,
whichever intruder that slot now holds. Each step the proxy sends every live TARGET what it
senses (`TargetSense`) and turns their answers (`TargetCommand`) into the world's steering
goals and waypoints (`World.target_policy`): lockstep waits for every live one; realtime
sends the senses with the step's view (`senses_early`) and takes what came within the step.
One that is gone or late holds where it is, its waypoint kept.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from swarm.config import ScenarioCfg
from swarm.protocol.codec import encode
from swarm.protocol.messages import TargetCommand, TargetSense, as_points, as_poses
from swarm.world import targets as tg
from swarm.world.sim import World, target_ranges
from world_server.liveness import Liveness, ServerStats

# (want, accept, what, live) -> robot -> answer: the server's wait for answers
WaitFor = Callable[[set[int], Callable[[Any], int | None], str, set[int]], dict[int, Any]]


class TargetProxy:
    def __init__(self, world: World, cfg: ScenarioCfg, robots: list[int],
                 publish: Callable[[int, bytes], None], liveness: Liveness,
                 stats: ServerStats, wait_for: WaitFor, drain: Callable[[], None]) -> None:
        self.world, self.cfg, self.robots = world, cfg, robots
        self._publish, self._liveness, self._stats = publish, liveness, stats
        self._wait_for, self._drain = wait_for, drain
        self.commands: dict[int, TargetCommand] = {}  # robot -> its newest answer
        self._sensed_early = -1  # realtime: the step whose senses went out with its view
        self._sensed_waypoints = np.empty((0, 2))  # the waypoints those senses carried

    def take(self, msg: TargetCommand) -> None:
        """Keep a TARGET's answer, whoever was waiting for something else."""
        self.commands[msg.robot] = msg

    def publish_senses(self, swats: tg.Swats) -> None:
        """Send each live TARGET robot what it senses now (SWATs as `swats` give them)."""
        w, d = self.world, self.world.n_defenders
        step = w.step_count
        pose = w.pose[d:]
        sensing, threat, close = target_ranges(self.cfg)
        shares = tg.senses(pose[:, :2], swats, w.pool.pos, sensing, threat, close)
        live = self._liveness.targets_live
        for k, (ri, si) in enumerate(shares):
            robot = self.robots[k]
            if robot in live:
                self._publish(robot, encode(TargetSense(
                    step=step, robot=robot, intruder=int(w.target_ids[k]),
                    pose=as_poses(pose[k:k + 1])[0], waypoint=as_points(w.waypoints[k:k + 1])[0],
                    resources=as_points(w.pool.pos[ri]),
                    swat_pose=as_poses(np.column_stack([swats.xy[si], swats.heading[si]])),
                    swat_speed=tuple(float(v) for v in swats.speed[si]))))
        self._sensed_waypoints = w.waypoints.copy()

    def senses_early(self) -> None:
        """Realtime: the TARGETs' senses go out with the step's view (SWAT speeds of the
        last commands), so that they answer within the step's period, beside the
        defenders, instead of after it."""
        w = self.world
        s = w.n_swat
        self.publish_senses(tg.Swats(w.pose[:s, :2], w.pose[:s, 2], w.last_cmd[:s, 0]))
        self._sensed_early = w.step_count

    def policy(self, swats: tg.Swats) -> tuple[np.ndarray, np.ndarray]:
        """The TARGET robots' decisions of this step (`World.target_policy`)."""
        w, d = self.world, self.world.n_defenders
        step = w.step_count
        live = self._liveness.targets_live
        early = self._sensed_early == step  # realtime sent them with the view
        if early:
            self._drain()  # what is already here
            got = {r: m for r, m in self.commands.items() if m.step == step}
            self._stats.count_late(r for r in live if r not in got)
        else:
            self.publish_senses(swats)
            got = self._wait_for(set(self.robots), lambda m: _target_command_of(m, step),
                                 "TARGET command", live)
        return target_decisions(w.pose[d:, :2], w.waypoints,
                                self._sensed_waypoints if early else None,
                                self.robots, got, self.cfg.world.size)


def target_decisions(xy: np.ndarray, waypoints: np.ndarray, sensed: np.ndarray | None,
                     robots: list[int], got: dict[int, TargetCommand],
                     size: float) -> tuple[np.ndarray, np.ndarray]:
    """(steering goals, waypoints) of the TARGETs (rows as `robots`, world ids) from their
    answers `got`: one that did not answer holds where it is (`xy`), its waypoint kept; an
    answer's waypoint is clipped to the workspace. Realtime passes the waypoints its
    senses carried (`sensed`): a waypoint the world redrew since (the target reached it)
    stands and the target heads for it, since the answer was about the old one."""
    goal, out = xy.copy(), waypoints.copy()
    redrawn = (np.zeros(len(out), dtype=bool) if sensed is None
               else (waypoints != sensed).any(axis=1))
    for k, robot in enumerate(robots):
        if redrawn[k]:
            goal[k] = waypoints[k]
        elif robot in got:
            goal[k] = got[robot].goal
            out[k] = np.clip(got[robot].waypoint, 0.0, size)
    return goal, out


def _target_command_of(m: Any, step: int) -> int | None:
    return m.robot if isinstance(m, TargetCommand) and m.step == step else None


__all__ = ["TargetProxy", "target_decisions"]
