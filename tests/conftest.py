"""The suite's order: the longest work first, so that two xdist workers finish together.

pytest-xdist (`--dist loadgroup`) hands the tests to the workers in collection order. The
integration tests come first, the lab tests (test_lab*.py: a minute or so of timed faults
each, mostly waiting) taking turns with the others (which start processes and keep the
cores busy), so that a lab test's waits overlap another test's work; then the unit
tests, many and short, which fill the end. The order within each kind is the files' own.
"""
from __future__ import annotations

from itertools import chain, zip_longest

import pytest


def _kind(item: pytest.Item) -> str:
    if "integration" not in item.path.parts:
        return "unit"
    return "lab" if item.path.name.startswith("test_lab") else "integration"


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    kinds: dict[str, list[pytest.Item]] = {"lab": [], "integration": [], "unit": []}
    for item in items:
        kinds[_kind(item)].append(item)
    turns = chain.from_iterable(zip_longest(kinds["lab"], kinds["integration"]))
    items[:] = [i for i in turns if i is not None] + kinds["unit"]
