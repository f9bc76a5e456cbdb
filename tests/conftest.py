"""Shared pytest fixtures and markers."""

import pytest
from pydrake.solvers import MosekSolver


def _mosek_ready():
    solver = MosekSolver()
    return solver.available() and solver.enabled()


def pytest_collection_modifyitems(config, items):
    # Tests that need MOSEK skip cleanly where it is absent or unlicensed.
    if _mosek_ready():
        return
    skip = pytest.mark.skip(reason="MOSEK is not available or not licensed")
    for item in items:
        if "mosek" in item.keywords:
            item.add_marker(skip)
