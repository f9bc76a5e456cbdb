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


def two_oscillators(weak=0.3, damping=0.0, nu_extra=0):
    """A small LPV test model with a known sparse answer.

    Two decoupled unit masses (stiffness 1 + rho and 2, rho in [0, 1]).
    Actuators: 0 on mass 0, 1 on mass 1, 2 a ``weak`` copy of 0, 3 (and
    ``nu_extra`` more) with no effect. z = [x; 0.1 u], Dw = 0.
    """
    from drake_sparse.model.lpv import AffineLpvModel

    A0 = np.block([
        [np.zeros((2, 2)), np.eye(2)],
        [-np.diag([1.0, 2.0]), -damping * np.eye(2)],
    ])
    A1 = np.zeros((4, 4))
    A1[2, 0] = -1.0
    b = np.vstack([np.zeros((2, 2)), np.eye(2)])
    Bu = np.hstack([b, weak * b[:, :1], np.zeros((4, 1 + nu_extra))])
    nu = Bu.shape[1]
    return AffineLpvModel(
        A=[A0, A1], Bu=Bu, Bw=b,
        Cz=np.vstack([np.eye(4), np.zeros((nu, 4))]),
        Du=np.vstack([np.zeros((4, nu)), 0.1 * np.eye(nu)]),
        Dw=np.zeros((4 + nu, 2)), rho_lower=[0.0], rho_upper=[1.0],
        parameter_names=["extra_stiffness"], name="two_oscillators",
    )
