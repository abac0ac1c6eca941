"""Chains of switches (paper Defs. 2-4) represented by their effect on a base assignment.

A chain applied to a base assignment nu leaves every robot it touched on the task of that
robot's *last* switch. Its effect is therefore a `Delta`: a sorted tuple of (robot, task)
pairs for the robots whose task differs from nu. Two chains with the same delta give the
same assignment and the same utility, which is what deduplication exploits.
"""
from __future__ import annotations

import hashlib
from typing import Any

import numpy as np

from swarm.model.problem import IDLE, CoalitionProblem
from swarm.model.team import TeamUtility, mask_of
from swarm.protocol.coalition import Delta

EMPTY: Delta = ()


def assignment_key(assign: np.ndarray) -> int:
    """A 63-bit fingerprint of an assignment; used to tie-break consensus and tag chains."""
    digest = hashlib.blake2b(np.ascontiguousarray(assign, dtype=np.int64).tobytes(),
                             digest_size=8).digest()
    return int.from_bytes(digest, "little") >> 1


def apply(delta: Delta, base: np.ndarray) -> np.ndarray:
    out = base.copy()
    for r, t in delta:
        out[r] = t
    return out


class GainEvaluator:
    """Delta rho of a delta against one base assignment, from the changed tasks only.

    rho(Xi(nu)) = rho(nu) + sum over changed tasks of Delta f_m / M: what the paper's
    robot computes locally (eq. 8 and the text after it).
    """

    def __init__(self, team: TeamUtility, base: np.ndarray,
                 parent: GainEvaluator | None = None) -> None:
        self.team = team
        self.base = base
        self.base_tuple = tuple(base.tolist())
        self.base_list: list[int] = list(self.base_tuple)
        if parent is None:
            coalitions = team.coalitions(base)
            self.masks = [mask_of(c) for c in coalitions]  # task -> bitmask of its members
            self._values = [team.f(m, c) for m, c in enumerate(coalitions)]
        else:
            self._derive(parent)
        self.rho = sum(self._values) / team.divisor
        self._memo: dict[Delta, float] = {}
        self._after: dict[Delta, dict[int, list[Any]]] = {}
        self._solo: dict[tuple[int, int, bool], float] = {}
        self._joins: dict[int, dict[int, float]] = {}

    def _derive(self, parent: GainEvaluator) -> None:
        """Members and task values from a parent base, redoing only the changed tasks."""
        masks = self.masks = list(parent.masks)
        self._values = list(parent._values)
        old, new = parent.base_list, self.base_list
        changed: set[int] = set()
        for r in np.flatnonzero(self.base != parent.base).tolist():
            if old[r] != IDLE:
                masks[old[r]] &= ~(1 << r)
                changed.add(old[r])
            if new[r] != IDLE:
                masks[new[r]] |= 1 << r
                changed.add(new[r])
        for m in sorted(changed):
            self._values[m] = self.team.f_mask(m, masks[m])

    def gain(self, delta: Delta) -> float:
        """Delta rho of `delta` (memoised): for each task it touches, in the order of the
        set of touched tasks, f_m of the changed members minus f_m of the base's, over M."""
        g = self._memo.get(delta)
        if g is not None:
            return g
        base = self.base_list
        adds: dict[int, int] = {}  # task -> bitmask of the robots that join it
        drops: dict[int, int] = {}  # task -> bitmask of the robots that leave it
        for r, t in delta:
            old = base[r]
            if old != IDLE:
                drops[old] = drops.get(old, 0) | (1 << r)
            if t != IDLE:
                adds[t] = adds.get(t, 0) | (1 << r)
        f_mask = self.team.f_mask
        masks, values = self.masks, self._values
        total = 0.0
        for m in set(adds) | set(drops):
            total += f_mask(m, (masks[m] & ~drops.get(m, 0)) | adds.get(m, 0)) - values[m]
        g = total / self.team.divisor
        self._memo[delta] = g
        return g

    def after(self, delta: Delta) -> dict[int, list[Any]]:
        """The members, once `delta` is applied, of each task that it touches, each as
        [bitmask of members, f_m of them or None until `moves` needs it] (memoised: a chain
        broadcast to a robot's neighbours is extended by each of them; a robot's own
        utility cache, as an agent has, evaluates only the tasks it can leave or join).
        Members are bitmasks (bit r: robot r), so that a member more or less is an int
        operation and a memo key hashes in a few words (`TeamUtility.f_mask`)."""
        got = self._after.get(delta)
        if got is not None:
            return got
        base = self.base_list
        masks = self.masks
        got = self._after[delta] = {}
        for r, t in delta:
            if t != IDLE:
                entry = got.get(t)
                if entry is None:
                    got[t] = [masks[t] | (1 << r), None]
                else:
                    entry[0] |= 1 << r
            old = base[r]
            if old != IDLE and old != t:
                entry = got.get(old)
                if entry is None:
                    got[old] = [masks[old] & ~(1 << r), None]
                else:
                    entry[0] &= ~(1 << r)
        return got

    def joins(self, robot: int, options: tuple[int, ...]) -> dict[int, float]:
        """Change of f_m / M when `robot` joins task m of its options as it stands in the
        base (what joining m adds on any chain that leaves m alone); memoised per robot."""
        got = self._joins.get(robot)
        if got is None:
            got = self._joins[robot] = {
                m: self.solo_change(m, robot, True) for m in options if m != IDLE}
        return got

    def moves(self, delta: Delta, robot: int, cur: int,
              options: frozenset[int]) -> tuple[float, dict[int, float]]:
        """What `robot`'s switches on top of `delta` change, with `robot` now on `cur`: the
        change of f_m / M when it leaves `cur` (0 when idle), and the change when it joins
        each task of its `options` that the delta touches (for the others see `joins`).
        One call per extended chain: the hot path of KS-COAL."""
        after = self.after(delta)
        f_mask = self.team.f_mask
        mm = self.team.divisor
        bit = 1 << robot
        leave = self.leave(after, robot, cur)
        touched: dict[int, float] = {}
        for m, got in after.items():
            if m != cur and m in options:
                members, value = got
                if value is None:
                    value = got[1] = f_mask(m, members)
                touched[m] = (f_mask(m, members | bit) - value) / mm
        return leave, touched

    def leave(self, after: dict[int, list[Any]], robot: int, cur: int) -> float:
        """Change of f_m / M when `robot` leaves `cur` (0 when idle) on the chain whose
        touched tasks are `after` (`after(delta)`)."""
        if cur == IDLE:
            return 0.0
        got = after.get(cur)
        if got is None:  # a task the delta leaves alone
            return self.solo_change(cur, robot, False)
        members, value = got
        if value is None:
            value = got[1] = self.team.f_mask(cur, members)
        return (self.team.f_mask(cur, members & ~(1 << robot)) - value) / self.team.divisor

    def solo_change(self, m: int, robot: int, add: bool) -> float:
        """Change of f_m / M when `robot` joins (add) or leaves task m as it stands in the
        base: the same on every chain that leaves m alone (memoised)."""
        key = (m, robot, add)
        got = self._solo.get(key)
        if got is None:
            coal = self.masks[m]
            changed = coal | (1 << robot) if add else coal & ~(1 << robot)
            got = self._solo[key] = (self.team.f_mask(m, changed) - self._values[m]) / self.team.divisor
        return got


class BaseCache:
    """GainEvaluators by assignment fingerprint, so robots of one process that hold the
    same best share one memo (a pure cache: results do not depend on it)."""

    def __init__(self, team: TeamUtility, size: int = 64) -> None:
        self.team = team
        self.size = size
        self._by_key: dict[int, GainEvaluator] = {}
        # key -> (best as received, as an array) of received bests found valid: a best is
        # broadcast to every neighbour, so most robots of a process check one already checked
        self._valid: dict[int, tuple[tuple[int, ...], np.ndarray]] = {}

    def checked(self, key: int, best: tuple[int, ...],
                problem: CoalitionProblem) -> np.ndarray | None:
        """A received best as an array if it is a valid assignment with that key, else None
        (no evaluator is built)."""
        ev = self._by_key.get(key)
        if ev is not None:
            return ev.base if ev.base_tuple == best else None
        known = self._valid.get(key)
        if known is not None and type(best) is tuple:
            return known[1] if known[0] is best or known[0] == best else None
        try:
            cand = np.asarray(best, dtype=np.int64)
        except (TypeError, ValueError, OverflowError):
            return None
        if not problem.is_valid(cand) or assignment_key(cand) != key:
            return None
        if type(best) is tuple:
            if len(self._valid) >= self.size:
                self._valid.pop(next(iter(self._valid)))
            self._valid[key] = (best, cand)
        return cand

    def get(self, key: int, assign: np.ndarray,
            parent: GainEvaluator | None = None) -> GainEvaluator:
        """The evaluator of `assign` (fingerprint `key`), derived from `parent` if given."""
        ev = self._by_key.get(key)
        if ev is None:
            if len(self._by_key) >= self.size:
                self._by_key.pop(next(iter(self._by_key)))
            ev = self._by_key[key] = GainEvaluator(self.team, assign, parent)
        return ev
