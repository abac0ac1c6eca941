"""What the world server keeps of an episode: every step's assignment (for the summary), and
on request the trajectory (`--trajectory`, a .npz) and an MCAP recording of ROS 2 messages
(`--mcap`), each robot under its ROS 2 name."""
from __future__ import annotations

import numpy as np

from swarm.protocol import ros2
from swarm.protocol.bag import McapRecorder, Trajectory
from swarm.world.sim import World


class Recorder:
    def __init__(self, world: World, trajectory: str | None, mcap: str | None) -> None:
        d = world.n_defenders
        # every robot's ROS 2 name: the recordings' topics
        teams = ros2.teams_of(world.n_swat, world.n_scout, world.n_target)
        names = [ros2.robot_name(teams[r], r) for r in sorted(teams)]
        self.trajectory_path = trajectory
        self.trajectory = Trajectory(names, d) if trajectory or mcap else None
        self.mcap: McapRecorder | None = McapRecorder(mcap, names, d) if mcap else None
        self.assignments: list[list[int]] = []  # per step: task id of each defender (-1)

    def start(self, start_ns: int) -> None:
        """The wall time of step 0 (ns since the epoch)."""
        for rec in (self.trajectory, self.mcap):
            if rec is not None:
                rec.start_ns = start_ns

    def step(self, step: int, world: World, tasks: list[int], score: tuple[int, int, int],
             utility: float) -> None:
        """Step `step`: the defenders' task ids (`tasks`, -1 idle), the score and utility."""
        self.assignments.append(tasks)
        if self.trajectory is None and self.mcap is None:
            return
        args = (world.time, world.pose, world.last_cmd, np.array(tasks))
        if self.trajectory is not None:
            self.trajectory.add(step, *args, *score, utility)
        if self.mcap is not None:
            self.mcap.step(*args, score, utility)

    def close(self) -> None:
        if self.mcap is not None:
            self.mcap.close()

    def save(self) -> None:
        """The trajectory, where one was asked for."""
        if self.trajectory is not None and self.trajectory_path:
            self.trajectory.save(self.trajectory_path)


__all__ = ["Recorder"]
