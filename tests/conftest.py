"""The suite's order: the longest work first, so that two xdist workers finish together.

pytest-xdist (`--dist loadgroup`) hands the tests to the workers in collection order. The
lab tests (test_lab*.py), a minute or so of timed faults each and mostly waiting, go first,
so that they run beside everything else instead of after it; then the other integration
tests, which start processes; then the unit tests that train or solve at some size (NAC,
RL, the benches, the coalition algorithms: up to 13 s each); then the other unit tests,
many and short, which fill the end. The order within each part is the files' own.
"""
from __future__ import annotations

import pytest

HEAVY_UNITS = {"nac", "rl", "bench", "coalition"}  # folders under tests/unit, and tests/bench


def _rank(item: pytest.Item) -> int:
    parts = item.path.parts
    if "integration" in parts:
        return 0 if item.path.name.startswith("test_lab") else 1
    return 2 if HEAVY_UNITS & set(parts[-3:-1]) else 3


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    items.sort(key=_rank)  # stable: each part keeps its order
