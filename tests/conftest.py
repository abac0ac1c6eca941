"""The suite's order: the longest work first, so that the xdist workers finish together.

pytest-xdist (`--dist loadgroup`) hands the tests to the workers in collection order. The
lab tests (test_lab*.py), a minute or so of timed faults each and mostly waiting, go first,
so that they run beside everything else instead of after it; then the other integration
tests, which start processes; then the unit tests, many and short, which fill the end.
The order within each part is the files' own.

Hypothesis draws the same examples on every run (a fixed seed per test, no example
database), so that a run never fails on an example the run before it did not draw;
`--hypothesis-profile explore` draws new ones each run, to look for counterexamples.
"""
from __future__ import annotations

import pytest
from hypothesis import settings

settings.register_profile("suite", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile("suite")


def _rank(item: pytest.Item) -> int:
    if "integration" not in item.path.parts:
        return 2
    return 0 if item.path.name.startswith("test_lab") else 1


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    items.sort(key=_rank)  # stable: each part keeps its order
