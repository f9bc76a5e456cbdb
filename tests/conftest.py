"""Shared pytest fixtures and markers."""

from dataclasses import dataclass

import numpy as np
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


@dataclass
class GainDesign:
    """A test double with SparseDesign's controller interface.

    Holds a gain stack ``[K0, ..., Kp]`` (for example a scipy LQR gain),
    a model (for its rho box) and the active actuators.
    """

    K: np.ndarray
    model: object
    actuators: list

    def gain_coefficients(self):
        return self.K
