"""Task utility functions f_m(C) (paper eq. 1) and their registry by `kind`.

A utility maps a coalition -- an int array of robot *indices* into the problem's robot
table -- to a non-negative float, zero for the empty coalition. Generic kinds are defined
here (docs/ks_coal.md); the scenario kinds (`explore`, `capture`, `defend`) register
themselves from `swarm.tasks`.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol

import numpy as np

from swarm import numerics as nm
from swarm.errors import ProblemError
from swarm.model.validate import (
    as_dict,
    as_float,
    as_list,
    need,
    positive_field,
    reject_unknown,
    robot_key,
)


@dataclass(frozen=True)
class RobotTable:
    """Per-robot arrays the utilities read; index i is the i-th robot of the problem."""

    ids: np.ndarray  # (N,) int64 robot ids as in the file
    pos: np.ndarray  # (N, 2) metres; NaN where the problem gives no state
    heading: np.ndarray  # (N,) radians; NaN where unknown
    speed: np.ndarray  # (N,) m/s; NaN where unknown

    @property
    def index_of(self) -> dict[int, int]:
        return {int(r): i for i, r in enumerate(self.ids)}

    def indices_for(self, key_ids: dict[str, Any], where: str) -> dict[int, Any]:
        """Map a JSON object keyed by robot id strings to {robot index: value}."""
        idx = self.index_of
        out: dict[int, Any] = {}
        for key, val in as_dict(key_ids, where).items():
            out[robot_key(key, idx, f"{where}.{key}")] = val
        return out


class Utility(Protocol):
    """f_m: coalition (robot indices) -> utility >= 0, with f_m(empty) = 0."""

    kind: ClassVar[str]

    def value(self, members: np.ndarray) -> float: ...

    def to_json(self, robots: RobotTable) -> dict[str, Any]: ...


def batch_values(u: Utility, pool: np.ndarray, masks: np.ndarray) -> np.ndarray:
    """(K,) float64: f(pool[masks[k]]) for each row of the boolean (K, len(pool)) `masks`.

    `pool` holds distinct robot indices. A utility may define ``values(pool, masks)``, a
    vectorised form equal to `value` up to rounding (every kind of the package does);
    otherwise `value` is called once per non-empty row, and an empty row is 0."""
    masks = np.asarray(masks, dtype=bool)
    pool = np.asarray(pool, dtype=np.int64)
    fn = getattr(u, "values", None)
    if fn is not None:
        return np.asarray(fn(pool, masks), dtype=np.float64)
    return np.array([float(u.value(pool[row])) if row.any() else 0.0 for row in masks],
                    dtype=np.float64)


def batch_values_many(requests: Sequence[tuple[Utility, np.ndarray, np.ndarray]],
                      ) -> list[np.ndarray]:
    """``[batch_values(u, pool, masks) for u, pool, masks in requests]``, the same values,
    with the requests of a kind that defines ``values_many(requests)`` (a static method:
    `capture_time`'s takes one `exp` over all of them) answered in one call."""
    out: list[np.ndarray] = [np.zeros(0)] * len(requests)
    grouped: dict[Any, list[int]] = {}  # kind (a class) -> its requests
    for i, (u, pool, masks) in enumerate(requests):
        if hasattr(type(u), "values_many"):
            grouped.setdefault(type(u), []).append(i)
        else:
            out[i] = batch_values(u, pool, masks)
    for kind, idx in grouped.items():
        got = kind.values_many([(requests[i][0], np.asarray(requests[i][1], dtype=np.int64),
                                 np.asarray(requests[i][2], dtype=bool)) for i in idx])
        for i, v in zip(idx, got, strict=True):
            out[i] = np.asarray(v, dtype=np.float64)
    return out


def _masked_prod(factor: np.ndarray, masks: np.ndarray) -> np.ndarray:
    """(K,) product of `factor` over each row's members (1 for an empty row)."""
    return np.prod(np.where(masks, factor[None, :], 1.0), axis=1)


UtilityParser = Callable[[dict[str, Any], RobotTable, str], Utility]
UTILITY_KINDS: dict[str, UtilityParser] = {}


def register_utility(kind: str) -> Callable[[UtilityParser], UtilityParser]:
    """Decorator: `fn(spec, robots, where) -> Utility` parses the utility kind `kind` of a
    problem file (examples/custom_utility.py). The scenario kinds (`explore`, `capture`,
    `defend`) register when `swarm.tasks` is imported."""
    def deco(fn: UtilityParser) -> UtilityParser:
        UTILITY_KINDS[kind] = fn
        return fn

    return deco


register = register_utility


def parse_utility(spec: Any, robots: RobotTable, where: str) -> Utility:
    """Build a Utility from its JSON spec; refuses unknown kinds and bad fields."""

    spec = as_dict(spec, where)
    kind = need(spec, "kind", where)
    if kind not in UTILITY_KINDS:
        known = ", ".join(sorted(UTILITY_KINDS))
        hint = "" if "capture" in UTILITY_KINDS else \
            "; the scenario kinds register when swarm.tasks is imported: swarm.load_problem"
        raise ProblemError(f"{where}.kind",
                           f"unknown utility kind {kind!r} (known: {known}{hint})")
    return UTILITY_KINDS[kind](spec, robots, where)


def _per_robot(robots: RobotTable, spec: dict[str, Any], key: str, where: str,
               lo: float, hi: float | None) -> np.ndarray:
    arr = np.zeros(len(robots.ids))
    for i, v in robots.indices_for(need(spec, key, where), f"{where}.{key}").items():
        f = as_float(v, f"{where}.{key}.{int(robots.ids[i])}", minimum=lo)
        if hi is not None and f > hi:
            raise ProblemError(f"{where}.{key}.{int(robots.ids[i])}", f"must be <= {hi}, got {f}")
        arr[i] = f
    return arr


def _by_id(robots: RobotTable, arr: np.ndarray) -> dict[str, float]:
    return {str(int(robots.ids[i])): float(arr[i]) for i in np.flatnonzero(arr)}


@dataclass(frozen=True, eq=False)
class Probabilistic:
    """f(C) = value * (1 - prod_{i in C} (1 - p_i)): independent success chances."""

    kind: ClassVar[str] = "probabilistic"
    v: float
    p: np.ndarray  # (N,) in [0, 1]

    def value(self, members: np.ndarray) -> float:
        if len(members) == 0:
            return 0.0
        return self.v * (1.0 - float(np.prod(1.0 - self.p[members])))

    def values(self, pool: np.ndarray, masks: np.ndarray) -> np.ndarray:
        return self.v * (1.0 - _masked_prod(1.0 - self.p[pool], masks))

    def to_json(self, robots: RobotTable) -> dict[str, Any]:
        return {"kind": self.kind, "value": self.v, "p": _by_id(robots, self.p)}


@dataclass(frozen=True, eq=False)
class SizeTable:
    """f(C) = table[min(|C|, len(table) - 1)]."""

    kind: ClassVar[str] = "size_table"
    table: tuple[float, ...]

    def value(self, members: np.ndarray) -> float:
        return self.table[min(len(members), len(self.table) - 1)]

    def values(self, pool: np.ndarray, masks: np.ndarray) -> np.ndarray:
        sizes = np.minimum(masks.sum(axis=1), len(self.table) - 1)
        return np.where(sizes > 0, np.asarray(self.table, dtype=np.float64)[sizes], 0.0)

    def to_json(self, robots: RobotTable) -> dict[str, Any]:
        return {"kind": self.kind, "table": list(self.table)}


@dataclass(frozen=True, eq=False)
class WeightedCap:
    """f(C) = value * min(1, sum_{i in C} w_i / cap): capped additive work."""

    kind: ClassVar[str] = "weighted_cap"
    v: float
    cap: float
    w: np.ndarray

    def value(self, members: np.ndarray) -> float:
        if len(members) == 0:
            return 0.0
        return self.v * min(1.0, float(self.w[members].sum()) / self.cap)

    def values(self, pool: np.ndarray, masks: np.ndarray) -> np.ndarray:
        return self.v * np.minimum(1.0, nm.matvec(masks, self.w[pool]) / self.cap)

    def to_json(self, robots: RobotTable) -> dict[str, Any]:
        return {"kind": self.kind, "value": self.v, "cap": self.cap, "w": _by_id(robots, self.w)}


@register("probabilistic")
def _parse_probabilistic(spec: dict[str, Any], robots: RobotTable, where: str) -> Utility:
    reject_unknown(spec, {"kind", "value", "p"}, where)
    v = as_float(need(spec, "value", where), f"{where}.value", minimum=0.0)
    return Probabilistic(v, _per_robot(robots, spec, "p", where, 0.0, 1.0))


@register("size_table")
def _parse_size_table(spec: dict[str, Any], robots: RobotTable, where: str) -> Utility:
    reject_unknown(spec, {"kind", "table"}, where)
    items = as_list(need(spec, "table", where), f"{where}.table")
    table = tuple(as_float(x, f"{where}.table[{i}]", minimum=0.0) for i, x in enumerate(items))
    if not table or table[0] != 0.0:
        raise ProblemError(f"{where}.table", "must start with 0.0 (the empty coalition's utility)")
    return SizeTable(table)


@register("weighted_cap")
def _parse_weighted_cap(spec: dict[str, Any], robots: RobotTable, where: str) -> Utility:
    reject_unknown(spec, {"kind", "value", "cap", "w"}, where)
    v = as_float(need(spec, "value", where), f"{where}.value", minimum=0.0)
    cap = positive_field(spec, "cap", where)
    return WeightedCap(v, cap, _per_robot(robots, spec, "w", where, 0.0, None))
