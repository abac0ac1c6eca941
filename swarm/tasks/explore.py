"""The `explore` task (region r, SCOUTs): sweep a region whose cells went unseen.

Scout i, `travel_i` seconds away from the region (distance to the region's square, zero
inside, over its speed), sweeps a share q_i = rate * exp(-travel_i / horizon) of it before
the next coordination; scouts sweep independently (Koopman's random-search law), so

    f(C) = weight * uncertainty * (1 - prod_{i in C} (1 - q_i))

which is monotone and submodular (the probabilistic form). `sweep_rate` gives `rate` from
the sensor and the time between two coordinations. Metres, seconds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from swarm import numerics as nm
from swarm.config import ScenarioCfg
from swarm.errors import ProblemError
from swarm.linear_assignment import linear_sum_assignment
from swarm.model.utility import RobotTable, Utility, register
from swarm.model.validate import as_float, as_point, need, positive_field, reject_unknown
from swarm.tasks.task_kind import Places, Point, TaskKind, in_list, nearest_ranked
from swarm.world.view import DefenderView


def sweep_rate(sensing: float, speed: float, window: float, half: float) -> float:
    """Koopman's random-search coverage 1 - exp(-2 r v T / A) of a square region of side
    2 * half by one scout (sensing radius r m, speed v m/s) within `window` seconds."""
    area = (2.0 * half) * (2.0 * half)
    return 1.0 - nm.exp1(-2.0 * sensing * speed * window / area)


def region_distance(pos: np.ndarray, center: np.ndarray, half: float) -> np.ndarray:
    """(N,) Euclidean distance from each point to the square |x - center|_inf <= half."""
    gap = np.maximum(np.abs(pos - center) - half, 0.0)
    return nm.hypot(gap[:, 0], gap[:, 1])


@dataclass(frozen=True, eq=False)
class Explore:
    """f(C) = weight * uncertainty * (1 - prod_{i in C} (1 - q_i))."""

    kind: ClassVar[str] = "explore"
    weight: float  # value of a fully uncertain region
    uncertainty: float  # share of the region's cells unseen for `stale` seconds, [0, 1]
    center: tuple[float, float]  # metres
    half: float  # half the region's side, metres
    rate: float  # share one scout on the spot sweeps before the next coordination, [0, 1]
    horizon: float  # travel-time discount, seconds
    pos: np.ndarray = field(repr=False)  # (N, 2) robot positions (the RobotTable's)
    speed: np.ndarray = field(repr=False)  # (N,) robot speeds
    share: np.ndarray = field(init=False, repr=False)  # (N,) q_i

    def __post_init__(self) -> None:
        dist = region_distance(self.pos, np.asarray(self.center), self.half)
        with np.errstate(divide="ignore", invalid="ignore"):
            travel = np.where(dist > 0.0, dist / self.speed, 0.0)
        q = self.rate * nm.exp(-travel / self.horizon)
        ok = np.isfinite(q) & np.all(np.isfinite(self.pos), axis=1) & (self.speed > 0.0)
        object.__setattr__(self, "share", np.where(ok, np.clip(q, 0.0, 1.0), 0.0))

    def value(self, members: np.ndarray) -> float:
        if len(members) == 0:
            return 0.0
        v = self.weight * self.uncertainty
        return v * (1.0 - float((1.0 - self.share[members]).prod()))

    def values(self, pool: np.ndarray, masks: np.ndarray) -> np.ndarray:
        """`value` of each row's members (swarm.model.utility.batch_values)."""
        kept = np.where(masks, 1.0 - self.share[pool][None, :], 1.0)
        return self.weight * self.uncertainty * (1.0 - np.prod(kept, axis=1))

    def to_json(self, robots: RobotTable) -> dict[str, Any]:
        return {"kind": self.kind, "weight": self.weight, "uncertainty": self.uncertainty,
                "center": list(self.center), "half": self.half, "rate": self.rate,
                "horizon": self.horizon}


def make_explore(weight: float, uncertainty: float, center: tuple[float, float], half: float,
                 rate: float, horizon: float, robots: RobotTable) -> Explore:
    """An Explore utility over the robot table's positions and speeds."""
    return Explore(float(weight), float(uncertainty), (float(center[0]), float(center[1])),
                   float(half), float(rate), float(horizon), robots.pos, robots.speed)


def unit_field(spec: dict[str, Any], key: str, where: str) -> float:
    v = as_float(need(spec, key, where), f"{where}.{key}", minimum=0.0)
    if v > 1.0:
        raise ProblemError(f"{where}.{key}", f"must be <= 1, got {v}")
    return v


@register("explore")
def _parse_explore(spec: dict[str, Any], robots: RobotTable, where: str) -> Utility:
    reject_unknown(spec, {"kind", "weight", "uncertainty", "center", "half", "rate",
                          "horizon"}, where)
    weight = as_float(need(spec, "weight", where), f"{where}.weight", minimum=0.0)
    unc = unit_field(spec, "uncertainty", where)
    cx, cy = as_point(need(spec, "center", where), f"{where}.center")
    half = positive_field(spec, "half", where)
    rate = unit_field(spec, "rate", where)
    horizon = positive_field(spec, "horizon", where)
    return make_explore(weight, unc, (cx, cy), half, rate, horizon, robots)


# ---------------------------------------------------------------- the kind

EXPLORE_WEIGHT = 1.0  # value of a region whose cells are all uncertain


def cell_centres(view: DefenderView) -> np.ndarray:
    """(G, G, 2) centres of the in-workspace part of each coverage cell [row=y, col=x]."""
    g = view.cell_age.shape[0]
    lo = np.arange(g) * view.cell
    mid = (lo + np.minimum(lo + view.cell, view.size)) / 2.0
    cy, cx = np.meshgrid(mid, mid, indexing="ij")
    return np.stack([cx, cy], axis=2)


def region_cells(view: DefenderView, region: int) -> tuple[np.ndarray, np.ndarray]:
    """(centres (C, 2), ages (C,)) of the cells of a region: those whose centre is nearest
    (L-inf) to the region's centre."""
    xy = cell_centres(view).reshape(-1, 2)
    linf = np.max(np.abs(xy[:, None, :] - view.region_centers[None]), axis=2)
    mine = np.argmin(linf, axis=1) == region
    return xy[mine], view.cell_age.reshape(-1)[mine]


def explore_goals(pos: np.ndarray, cells: np.ndarray, ages: np.ndarray, band: float,
                  fallback: np.ndarray) -> np.ndarray:
    """(m, 2) distinct target cells for m scouts: the cells within `band` seconds of the
    oldest age (all never-seen cells, age inf, tie), topped up to m with the next oldest,
    matched to the scouts by the Hungarian method on distance. Scouts left without a cell
    (more scouts than cells) go to `fallback`."""
    goals = np.tile(np.asarray(fallback, float), (len(pos), 1))
    if len(cells) == 0 or len(pos) == 0:
        return goals
    order = np.argsort(-ages, kind="stable")
    cand = np.flatnonzero(ages >= ages[order[0]] - band)
    if len(cand) < len(pos):
        cand = order[:len(pos)]
    cost = nm.norm2(pos[:, None, :] - cells[cand][None])
    rows, cols = linear_sum_assignment(cost)
    goals[rows] = cells[cand[cols]]
    return goals


def _refs(view: DefenderView) -> list[int]:
    return list(range(len(view.region_centers)))


def _utilities(view: DefenderView, cfg: ScenarioCfg, table: RobotTable) -> list[Utility]:
    window = cfg.coordination.period * cfg.world.dt
    rate = sweep_rate(cfg.scout.sensing, cfg.scout.speed, window, view.region_half)
    return [make_explore(EXPLORE_WEIGHT, float(np.clip(view.region_uncertainty[r], 0.0, 1.0)),
                         tuple(c), view.region_half, rate, cfg.tasks.horizon, table)
            for r, c in enumerate(view.region_centers)]


def _capable(view: DefenderView, cfg: ScenarioCfg) -> list[list[int]]:
    return nearest_ranked(view.pose[:, :2], view.region_centers, math.inf, cfg.tasks.max_explore)


def _goals(view: DefenderView, ref: int, members: np.ndarray, cfg: ScenarioCfg,
           utility: Utility | None) -> np.ndarray | None:
    if not 0 <= ref < len(view.region_centers):
        return None
    cells, ages = region_cells(view, ref)
    return explore_goals(view.pose[members, :2], cells, ages, cfg.world.dt,
                         view.region_centers[ref])


def _place(ref: int, places: Places) -> Point | None:
    return in_list(ref, places.region_centers)


# explore region r -> task id r; at most 100 regions (10 x 10)
KIND = TaskKind("explore", "scout", 0, 100, _refs, _utilities, _capable, _goals, _place,
                "world.regions: at most 10 per side (task ids of regions must stay below 100)")
