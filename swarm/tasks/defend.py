"""The `defend` task (resource cluster k, SWATs): guard a ring around the cluster.

Defenders stand evenly on a ring of radius R around the cluster's estimated mean; each
guards an arc of `arc` = 2 * capture range, so the ring needs n = ceil(2 pi R / arc) of
them. Defender i, `travel_i` seconds from the ring, counts w_i = exp(-travel_i / horizon):

    f(C) = value * min(1, sum_{i in C} w_i / n)

a concave function of a modular one, hence monotone and submodular. Metres, seconds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from swarm import numerics as nm
from swarm.config import ScenarioCfg
from swarm.linear_assignment import linear_sum_assignment
from swarm.model.utility import RobotTable, Utility, register
from swarm.model.validate import as_float, as_point, need, positive_field, reject_unknown
from swarm.tasks.task_kind import Places, Point, TaskKind, in_list, nearest_ranked
from swarm.world.view import DefenderView

RING_FACTOR = 3.0  # ring radius in cluster standard deviations beyond the capture range


def ring_radius(std: float, capture: float) -> float:
    """R = RING_FACTOR * std + capture, at least 2 * capture (metres): every resource of
    the cluster (within 3 std of the mean) lies inside the ring, and a target crossing
    the ring passes within capture range of a defender before it reaches one."""
    return max(RING_FACTOR * float(std) + capture, 2.0 * capture)


def defenders_needed(radius: float, arc: float) -> int:
    """n = ceil(2 pi R / arc): defenders that guard the whole ring."""
    return max(1, math.ceil(2.0 * math.pi * radius / arc - 1e-9))


def ring_distance(pos: np.ndarray, center: np.ndarray, radius: float) -> np.ndarray:
    """(N,) distance from each point to the ring | |x - center| - R |, metres."""
    return np.abs(nm.norm2(pos - center) - radius)


@dataclass(frozen=True, eq=False)
class Defend:
    """f(C) = value * min(1, sum_{i in C} w_i / n)."""

    kind: ClassVar[str] = "defend"
    v: float  # estimated value of the cluster
    center: tuple[float, float]  # estimated cluster mean, metres
    radius: float  # ring radius R, metres
    arc: float  # ring length one defender guards, metres
    horizon: float  # travel-time discount, seconds
    pos: np.ndarray = field(repr=False)  # (N, 2) robot positions (the RobotTable's)
    speed: np.ndarray = field(repr=False)  # (N,) robot speeds
    weight: np.ndarray = field(init=False, repr=False)  # (N,) w_i
    needed: int = field(init=False)

    def __post_init__(self) -> None:
        dist = ring_distance(self.pos, np.asarray(self.center), self.radius)
        with np.errstate(divide="ignore", invalid="ignore"):
            travel = np.where(dist > 0.0, dist / self.speed, 0.0)
        w = nm.exp(-travel / self.horizon)
        ok = np.isfinite(w) & np.all(np.isfinite(self.pos), axis=1) & (self.speed > 0.0)
        object.__setattr__(self, "weight", np.where(ok, w, 0.0))
        object.__setattr__(self, "needed", defenders_needed(self.radius, self.arc))

    def value(self, members: np.ndarray) -> float:
        if len(members) == 0:
            return 0.0
        return self.v * min(1.0, float(self.weight[members].sum()) / self.needed)

    def values(self, pool: np.ndarray, masks: np.ndarray) -> np.ndarray:
        """`value` of each row's members (swarm.model.utility.batch_values)."""
        return self.v * np.minimum(1.0, nm.matvec(masks, self.weight[pool]) / self.needed)

    def to_json(self, robots: RobotTable) -> dict[str, Any]:
        return {"kind": self.kind, "value": self.v, "center": list(self.center),
                "radius": self.radius, "arc": self.arc, "horizon": self.horizon}


def make_defend(value: float, center: tuple[float, float], radius: float, arc: float,
                horizon: float, robots: RobotTable) -> Defend:
    """A Defend utility over the robot table's positions and speeds."""
    return Defend(float(value), (float(center[0]), float(center[1])), float(radius),
                  float(arc), float(horizon), robots.pos, robots.speed)


@register("defend")
def _parse_defend(spec: dict[str, Any], robots: RobotTable, where: str) -> Utility:
    reject_unknown(spec, {"kind", "value", "center", "radius", "arc", "horizon"}, where)
    v = as_float(need(spec, "value", where), f"{where}.value", minimum=0.0)
    cx, cy = as_point(need(spec, "center", where), f"{where}.center")
    radius = positive_field(spec, "radius", where)
    arc = positive_field(spec, "arc", where)
    horizon = positive_field(spec, "horizon", where)
    return make_defend(v, (cx, cy), radius, arc, horizon, robots)


# ---------------------------------------------------------------- the kind

ARRIVAL_WEIGHT = 1.0  # value of one resource expected to arrive in a cluster


def cluster_value(count: float, weight: float, horizon: float, period: float) -> float:
    """Known available resources in the cluster plus ARRIVAL_WEIGHT times the resources
    expected to arrive in it over the horizon (one every `period` s, share `weight`)."""
    return float(count) + ARRIVAL_WEIGHT * float(weight) * horizon / period


def ring_slots(center: np.ndarray, radius: float, pos: np.ndarray) -> np.ndarray:
    """(m, 2) goals evenly spaced on the ring: the first defender (lowest id) keeps its
    bearing and goes radially, fixing the ring's phase; the others take the remaining
    slots by the Hungarian method on distance."""
    m = len(pos)
    if m == 0:
        return np.empty((0, 2))
    d0 = pos[0] - center
    phase = nm.atan2_1(float(d0[1]), float(d0[0])) if nm.norm2(d0) > 1e-9 else 0.0
    a = phase + 2.0 * np.pi * np.arange(m) / m
    sin_a, cos_a = nm.sincos(a)
    slots = center + radius * np.stack([cos_a, sin_a], axis=1)
    goals = np.empty((m, 2))
    goals[0] = slots[0]
    if m > 1:
        cost = nm.norm2(pos[1:, None, :] - slots[None, 1:])
        rows, cols = linear_sum_assignment(cost)
        goals[1 + rows] = slots[1 + cols]
    return goals


def _refs(view: DefenderView) -> list[int]:
    return list(range(len(view.cluster_means)))


def _utilities(view: DefenderView, cfg: ScenarioCfg, table: RobotTable) -> list[Utility]:
    cap = cfg.ranges.capture
    out: list[Utility] = []
    for k, mean in enumerate(view.cluster_means):
        v = cluster_value(view.cluster_count[k], view.cluster_weight[k], cfg.tasks.horizon,
                          cfg.resources.period)
        out.append(make_defend(v, tuple(mean), ring_radius(view.cluster_std[k], cap),
                               2.0 * cap, cfg.tasks.horizon, table))
    return out


def _capable(view: DefenderView, cfg: ScenarioCfg) -> list[list[int]]:
    return nearest_ranked(view.pose[:, :2], view.cluster_means, cfg.tasks.defend_reach,
                          cfg.tasks.max_defend)


def _goals(view: DefenderView, ref: int, members: np.ndarray, cfg: ScenarioCfg,
           utility: Utility | None) -> np.ndarray | None:
    pos = view.pose[members, :2]
    if 0 <= ref < len(view.cluster_means):
        c = view.cluster_means[ref]
        return ring_slots(c, ring_radius(view.cluster_std[ref], cfg.ranges.capture), pos)
    if isinstance(utility, Defend):  # the estimate lost the cluster: its last ring
        return ring_slots(np.asarray(utility.center), utility.radius, pos)
    return None


def _place(ref: int, places: Places) -> Point | None:
    return in_list(ref, places.cluster_means)


# defend cluster k -> task id 100 + k; at most 900 clusters
KIND = TaskKind("defend", "swat", 100, 900, _refs, _utilities, _capable, _goals, _place,
                "resources.clusters: at most 900")
