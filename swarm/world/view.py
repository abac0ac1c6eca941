"""What the defenders know at one step: the interface between world knowledge and tasks.

Built by `swarm.world.knowledge` only from what SCOUTs and SWATs have sensed (never the
true state of unseen targets or the true resource mixture); read by `swarm.tasks` to build
the coalition problem and the motion goals. Units: metres, seconds, radians.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class DefenderView:
    step: int
    time: float  # simulated seconds since the start
    size: float  # workspace side, metres (workspace is [0, size]^2)
    # defenders: every SCOUT and SWAT, in world-id order
    ids: np.ndarray  # (D,) int64 world robot ids
    is_scout: np.ndarray  # (D,) bool; False = SWAT
    pose: np.ndarray  # (D, 3) x, y, heading
    speed: np.ndarray  # (D,) reference speed, m/s
    # targets currently detected (sensed by any defender this step)
    target_ids: np.ndarray  # (T,) int64 target ids (a respawned target gets a new id)
    target_pos: np.ndarray  # (T, 2)
    target_speed: float  # reference speed of TARGET robots, m/s
    # exploration regions (row-major over the regions x regions grid)
    region_centers: np.ndarray  # (R, 2)
    region_half: float  # half the side of a region, metres
    region_uncertainty: np.ndarray  # (R,) in [0, 1]: share of its cells unseen for `stale` s
    cell_age: np.ndarray  # (G, G) seconds since each coverage cell was last seen; [row=y, col=x]
    cell: float  # coverage cell side, metres
    # resources known to be available, and the online estimate of the clusters
    resources: np.ndarray  # (Q, 2)
    cluster_means: np.ndarray  # (K, 2), K <= configured clusters (0 before any sighting)
    cluster_std: np.ndarray  # (K,) isotropic std estimate, metres
    cluster_weight: np.ndarray  # (K,) mixture weight estimate, sums to 1 when K > 0
    cluster_count: np.ndarray  # (K,) known available resources assigned to each cluster

    @property
    def n_defenders(self) -> int:
        return len(self.ids)


def keep_defenders(view: DefenderView, keep: np.ndarray) -> DefenderView:
    """The same view listing only the defenders in the (D,) bool mask `keep` (the live
    ones): a robot whose agent is gone is no longer a member of the team's problem."""
    k = np.asarray(keep, dtype=bool)
    return DefenderView(
        step=view.step, time=view.time, size=view.size, ids=view.ids[k],
        is_scout=view.is_scout[k], pose=view.pose[k], speed=view.speed[k],
        target_ids=view.target_ids, target_pos=view.target_pos,
        target_speed=view.target_speed, region_centers=view.region_centers,
        region_half=view.region_half, region_uncertainty=view.region_uncertainty,
        cell_age=view.cell_age, cell=view.cell, resources=view.resources,
        cluster_means=view.cluster_means, cluster_std=view.cluster_std,
        cluster_weight=view.cluster_weight, cluster_count=view.cluster_count)
