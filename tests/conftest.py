"""Test ordering for the parallel run (`make test` runs pytest with 2 xdist workers)."""

import pytest


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Start the tests marked ``slow`` first: the smoke pipeline alone takes most of the suite's time,
    so a worker that begins with it finishes while the other runs everything else."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
