"""Tests that building the wing stays cheap for many bars.

Diagram ``Build`` asks every LeafSystem which inputs feed its outputs
through. Without declared prerequisites Drake answers by converting the
system to Expression and walking the output's expression trees, which for
:class:`~drake_sparse.wing.WingForce` (kinematics of an N-bar chain) grows
exponentially with N: 22 s at N = 14, minutes at N = 20. These tests check
the answer comes from the dependency graph instead, and is still right.
Timings are in ``benchmarks/bench_scaling.py``, not here.
"""

import numpy as np
import pytest
from pydrake.symbolic import Expression

from drake_sparse.wing.lpv import wing_lpv_model
from drake_sparse.wing.plant import (
    MakeWingPlant,
    WingForce,
    WingForce_,
    WingParams,
)


@pytest.fixture
def symbolic_copies(monkeypatch):
    """Records every conversion of a WingForce to Expression."""
    impl = WingForce_[Expression]
    original = impl._construct_copy
    calls = []

    def counting(self, other, converter=None):
        calls.append(other)
        original(self, other, converter=converter)

    monkeypatch.setattr(impl, "_construct_copy", counting)
    return calls


def test_build_does_not_convert_wing_force_to_expression(symbolic_copies):
    MakeWingPlant(WingParams(num_bars=3))
    assert symbolic_copies == []
    # The probe does see a conversion when one happens.
    WingForce(params=WingParams(num_bars=2)).ToSymbolic()
    assert len(symbolic_copies) == 1


def test_wing_force_feedthrough_from_declared_prerequisites():
    # tau = -k1 q - k2 q^3 + J(q)^T (u + w): every input feeds it through.
    force = WingForce(params=WingParams(num_bars=2))
    out = force.get_generalized_force_output_port().get_index()
    for port in (
        force.get_state_input_port(),
        force.get_u_input_port(),
        force.get_w_input_port(),
    ):
        assert force.HasDirectFeedthrough(port.get_index(), out)


def _chain_at_rest(n, m, ell):
    """M0 and B0 of the straight chain of uniform bars, derived by hand.

    Bar k's centre of mass is at x_k = (k + 1/2) l; joint j at j l. At
    q = 0 its normal velocity is sum_{j <= k} (x_k - j l) dq_j and its
    angular velocity sum_{j <= k} dq_j, so M0[i, j] = sum over k >=
    max(i, j) of m (x_k - i l)(x_k - j l) + m l^2 / 12, and the normal
    force at bar i's centre does the work (x_i - j l) on joint j <= i.
    """
    x = (np.arange(n) + 0.5) * ell
    joints = np.arange(n) * ell
    M0 = np.zeros((n, n))
    for k in range(n):
        arm = np.where(np.arange(n) <= k, x[k] - joints, 0.0)
        M0 += m * np.outer(arm, arm)
        on = (np.arange(n) <= k).astype(float)
        M0 += m * ell**2 / 12 * np.outer(on, on)
    B0 = np.where(
        np.arange(n)[:, None] <= np.arange(n)[None, :],
        x[None, :] - joints[:, None],
        0.0,
    )
    return M0, B0


def test_large_wing_model_matches_analytic_chain():
    # N = 24 was out of reach before (Build alone took minutes at N = 20).
    # Reference: A0 = [0 I; -M0^-1 k1 0], Bu = [0; M0^-1 B0] with M0, B0
    # from _chain_at_rest (tolerance 1e-9 relative to the entries' scale).
    params = WingParams(num_bars=24, damping=0.3)
    n = params.num_bars
    M0, B0 = _chain_at_rest(n, params.mass, params.length)
    M0_inv = np.linalg.inv(M0)
    model = wing_lpv_model(params)
    A0, Bu = model.A[0], model.Bu[0]
    expected_A0 = np.block(
        [
            [np.zeros((n, n)), np.eye(n)],
            [-params.k1 * M0_inv, -params.damping * M0_inv],
        ]
    )
    expected_Bu = np.vstack([np.zeros((n, n)), M0_inv @ B0])
    for got, want in ((A0, expected_A0), (Bu, expected_Bu)):
        scale = np.abs(want).max()
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * scale)
    # A_j = -k2 M0^-1 e_j in the v rows, q column j.
    j = n - 1
    np.testing.assert_allclose(
        model.A[1 + j][n:, j],
        -params.k2 * M0_inv[:, j],
        rtol=0,
        atol=1e-9 * np.abs(M0_inv).max(),
    )
