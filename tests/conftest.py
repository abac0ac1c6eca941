"""The suite's order: the longest work first, so that two xdist workers finish together.

pytest-xdist (`--dist loadgroup`) hands the tests to the workers in collection order, a
group (`xdist_group`) as one unit. The lab group, several minutes of timed faults on one
worker, goes first so that it runs beside everything else instead of after it; then the
other integration tests, which start processes; then the unit tests, many and short, which
fill the end. The order within each part is the files' own.
"""
from __future__ import annotations

import pytest


def _rank(item: pytest.Item) -> int:
    group = item.get_closest_marker("xdist_group")
    if group is not None and "lab" in (*group.args, *group.kwargs.values()):
        return 0
    return 1 if "integration" in item.path.parts else 2


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    items.sort(key=_rank)  # stable: each part keeps its order
