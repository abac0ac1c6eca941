"""What the defenders know, built only from their observations (docs/world.md).

`Knowledge` folds `Observation`s (from `World.observe()`, or a robot's share of one via
`Observation.subset`) into: a coverage grid with the time each cell was last seen, the
targets detected at the latest update, the resources known to be available, and an online
GMM estimate of the resource clusters from every resource position ever seen. It never
reads the world: a resource that no defender has sensed is not known. Typical loop:

    kn = Knowledge(cfg)
    for _ in range(cfg.world.steps):
        kn.update(world.observe())
        view = kn.view()              # -> DefenderView for swarm.tasks
        world.step(commands(view))

Units: metres, seconds.
"""
from __future__ import annotations

import math

import numpy as np

from swarm import numerics as nm
from swarm.config import ScenarioCfg
from swarm.linear_assignment import linear_sum_assignment
from swarm.world.gmm import fit_spherical_gmm
from swarm.world.sim import Observation
from swarm.world.targets import pairs_within
from swarm.world.view import DefenderView

REG_COVAR = 1e-2  # variance floor of each fitted cluster, m^2 (std >= 0.1 m)
FORGET_SLACK = 1e-6  # a known resource is checked only when clearly inside a sensing disk, m


def cell_centres(size: float, cell: float) -> np.ndarray:
    """(G*G, 2) centres of the in-workspace part of each coverage cell, row-major
    [row = y index, col = x index]; G = ceil(size / cell)."""
    g = math.ceil(size / cell - 1e-9)
    lo = np.arange(g) * cell
    mid = (lo + np.minimum(lo + cell, size)) / 2.0
    cy, cx = np.meshgrid(mid, mid, indexing="ij")
    return np.stack([cx.ravel(), cy.ravel()], axis=1)


def region_index(xy: np.ndarray, size: float, regions: int) -> np.ndarray:
    """Row-major region index of each point over the regions x regions grid."""
    rc = np.clip(np.floor(xy / (size / regions)).astype(np.int64), 0, regions - 1)
    return rc[:, 1] * regions + rc[:, 0]


def _relabel(new: np.ndarray, old: np.ndarray) -> np.ndarray:
    """A permutation of the new components so that those matching an old mean (Hungarian,
    by distance) keep its index; so cluster k names the same cluster across refits."""
    if len(old) == 0:
        return np.arange(len(new))
    cost = nm.norm2(new[:, None, :] - old[None, :, :])
    rows, cols = linear_sum_assignment(cost)
    slot = np.full(len(new), -1)
    slot[rows] = cols
    rest = np.flatnonzero(slot < 0)
    slot[rest] = np.arange(len(old), len(old) + len(rest))
    return np.argsort(slot)


class Knowledge:
    """The defenders' pooled knowledge; `update(obs)` then `view()` each step.

    Cells never seen have age inf (uncertain from the start). The GMM (`swarm.world.gmm`,
    spherical covariances, K = min(configured clusters, resources ever seen), fixed
    `random_state`) is refitted only when new resources were seen and at least
    `refit_every` steps after the previous fit (the first sighting fits at once).
    """

    def __init__(self, cfg: ScenarioCfg, refit_every: int = 5, random_state: int = 0) -> None:
        self.cfg = cfg
        self.refit_every, self.random_state = refit_every, random_state
        w = cfg.world
        self.centres = cell_centres(w.size, w.cell)
        self.grid = math.ceil(w.size / w.cell - 1e-9)
        self.last_seen = np.full((self.grid, self.grid), -np.inf)
        self.cell_region = region_index(self.centres, w.size, w.regions)
        n_regions = w.regions * w.regions
        self.region_cells = np.bincount(self.cell_region, minlength=n_regions)
        side = w.size / w.regions
        ry, rx = np.divmod(np.arange(n_regions), w.regions)
        self.region_centers = np.stack([(rx + 0.5) * side, (ry + 0.5) * side], axis=1)
        self.region_half = side / 2.0
        self.resource_ids = np.empty(0, np.int64)  # known available, sorted by id
        self.resource_pos = np.empty((0, 2))
        self.seen_ids = np.empty(0, np.int64)  # every resource ever seen, sorted by id
        self.seen_pos = np.empty((0, 2))
        self.means, self.var, self.weights = np.empty((0, 2)), np.empty(0), np.empty(0)
        self._fit_step, self._fit_n = -(10**9), 0
        self._obs: Observation | None = None

    # ---- update ----------------------------------------------------------------------
    def update(self, obs: Observation) -> None:
        """Fold in one observation: coverage, known resources, the GMM estimate."""
        self._obs = obs
        xy, r = obs.pose[obs.sensors, :2], obs.sensing[obs.sensors]
        _, cells, _ = pairs_within(xy, self.centres, r)
        self.last_seen.flat[cells] = obs.time
        self._update_resources(obs, xy, r)
        if len(self.seen_ids) > self._fit_n and obs.step - self._fit_step >= self.refit_every:
            self._fit(obs.step)

    def _update_resources(self, obs: Observation, xy: np.ndarray, r: np.ndarray) -> None:
        ids, first = np.unique(obs.resource_ids, return_index=True)
        pos = obs.resource_pos[first]
        # forget a known resource whose place a defender senses now without it there
        _, inside, _ = pairs_within(xy, self.resource_pos, r - FORGET_SLACK)
        gone = np.zeros(len(self.resource_ids), dtype=bool)
        gone[inside] = True
        gone &= ~np.isin(self.resource_ids, ids)
        self.resource_ids, self.resource_pos = _merge(
            self.resource_ids[~gone], self.resource_pos[~gone], ids, pos)
        self.seen_ids, self.seen_pos = _merge(self.seen_ids, self.seen_pos, ids, pos)

    def _fit(self, step: int) -> None:
        means, var, weights = _fit_gmm(self.seen_pos, self.cfg.resources.clusters,
                                       self.random_state)
        order = _relabel(means, self.means)
        self.means, self.var, self.weights = means[order], var[order], weights[order]
        self._fit_step, self._fit_n = step, len(self.seen_ids)

    # ---- read ------------------------------------------------------------------------
    def cell_age(self, time: float) -> np.ndarray:
        """(G, G) seconds since each cell was last seen at `time`; inf if never seen."""
        return time - self.last_seen

    def region_uncertainty(self, time: float) -> np.ndarray:
        """(R,) share of each region's cells unseen for more than `tasks.stale` seconds."""
        stale = (self.cell_age(time) > self.cfg.tasks.stale).ravel()
        counts = np.bincount(self.cell_region[stale], minlength=len(self.region_cells))
        return np.divide(counts, self.region_cells, out=np.zeros(len(counts)),
                         where=self.region_cells > 0)

    def cluster_count(self) -> np.ndarray:
        """(K,) known available resources whose most likely component is k."""
        k = len(self.weights)
        if k == 0 or len(self.resource_pos) == 0:
            return np.zeros(k, dtype=np.int64)
        d2 = ((self.resource_pos[:, None, :] - self.means[None]) ** 2).sum(axis=2)
        logp = nm.log(self.weights) - nm.log(self.var) - d2 / (2.0 * self.var)
        return np.bincount(np.argmax(logp, axis=1), minlength=k).astype(np.int64)

    def detected_targets(self) -> tuple[np.ndarray, np.ndarray]:
        """(ids (T,), positions (T, 2)) of the targets sensed at the latest update."""
        assert self._obs is not None
        ids, first = np.unique(self._obs.target_ids, return_index=True)
        return ids, self._obs.target_pos[first]

    def view(self) -> DefenderView:
        """The DefenderView at the latest update (its step, time and defender roster)."""
        if self._obs is None:
            raise RuntimeError("Knowledge.view() needs one update(obs) first")
        obs, t = self._obs, self._obs.time
        tid, tpos = self.detected_targets()
        return DefenderView(
            step=obs.step, time=t, size=self.cfg.world.size, ids=obs.ids,
            is_scout=obs.is_scout, pose=obs.pose, speed=obs.speed,
            target_ids=tid, target_pos=tpos, target_speed=self.cfg.target.speed,
            region_centers=self.region_centers, region_half=self.region_half,
            region_uncertainty=self.region_uncertainty(t), cell_age=self.cell_age(t),
            cell=self.cfg.world.cell, resources=self.resource_pos.copy(),
            cluster_means=self.means.copy(), cluster_std=np.sqrt(self.var),
            cluster_weight=self.weights.copy(), cluster_count=self.cluster_count())


def _fit_gmm(pos: np.ndarray, clusters: int,
             random_state: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(means (K, 2), variances (K,), weights (K,)) of a spherical GMM with
    K = min(clusters, len(pos)); one point is its own cluster with the variance floor."""
    if len(pos) == 1:
        return pos.copy(), np.array([REG_COVAR]), np.ones(1)
    return fit_spherical_gmm(pos, min(clusters, len(pos)), REG_COVAR, random_state)


def _merge(ids: np.ndarray, pos: np.ndarray, new_ids: np.ndarray,
           new_pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Union of two id-keyed point sets, sorted by id (positions of known ids are kept)."""
    fresh = ~np.isin(new_ids, ids)
    all_ids = np.concatenate([ids, new_ids[fresh]])
    all_pos = np.concatenate([pos, new_pos[fresh]])
    order = np.argsort(all_ids, kind="stable")
    return all_ids[order], all_pos[order]
