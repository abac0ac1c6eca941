"""The world server's rule for the TARGET robots' answers (world_server.target_proxy.
target_decisions): a missing answer holds the target, an answer steers it and sets its
waypoint (clipped), and in realtime a waypoint redrawn after the senses went out stands."""
from __future__ import annotations

import numpy as np

from swarm.protocol.messages import TargetCommand
from world_server.target_proxy import target_decisions

XY = np.array([[10.0, 10.0], [50.0, 50.0], [90.0, 20.0]])
WAYPOINTS = np.array([[30.0, 30.0], [60.0, 80.0], [95.0, 95.0]])
ROBOTS = [170, 171, 172]


def test_answers_steer_and_missing_ones_hold():
    got = {170: TargetCommand(step=4, robot=170, goal=(12.0, 11.0), waypoint=(120.0, -5.0))}
    goal, way = target_decisions(XY, WAYPOINTS, None, ROBOTS, got, 100.0)
    assert goal.tolist() == [[12.0, 11.0], [50.0, 50.0], [90.0, 20.0]]
    assert way.tolist() == [[100.0, 0.0], [60.0, 80.0], [95.0, 95.0]]  # clipped; kept
    assert XY.tolist()[0] == [10.0, 10.0] and WAYPOINTS.tolist()[0] == [30.0, 30.0]


def test_realtime_a_waypoint_redrawn_since_the_senses_stands():
    """Target 171 reached its waypoint after its senses went out: the world drew it a new
    one, and its answer (about the old waypoint) must not bring the old one back."""
    sensed = WAYPOINTS.copy()
    sensed[1] = (50.0, 50.0)  # what its senses carried: the waypoint it has now reached
    got = {r: TargetCommand(step=4, robot=r, goal=(1.0, 2.0), waypoint=(50.0, 50.0))
           for r in ROBOTS}
    goal, way = target_decisions(XY, WAYPOINTS, sensed, ROBOTS, got, 100.0)
    assert goal[1].tolist() == [60.0, 80.0] and way[1].tolist() == [60.0, 80.0]
    assert goal[0].tolist() == [1.0, 2.0] and way[0].tolist() == [50.0, 50.0]
    # lockstep (no senses sent ahead): every answer counts
    goal, way = target_decisions(XY, WAYPOINTS, None, ROBOTS, got, 100.0)
    assert goal[1].tolist() == [1.0, 2.0] and way[1].tolist() == [50.0, 50.0]
