"""Small LMI programs and CVXOPT KKT captures, for the solver tests."""

import copy

import numpy as np
import scipy.sparse as sp
from conftest import two_oscillators
from cvxopt import matrix, misc

from drake_sparse.solvers.cvxopt_solver import solve_with_cvxopt
from drake_sparse.solvers.kkt import sparse_lmi_kkt as cvxopt_kkt


def symmetrised(v, kkt):
    """The 's' blocks of CVXOPT-stored vectors (columns) made symmetric
    from their lower triangles (what CVXOPT reads)."""
    v = np.array(v, dtype=float, copy=True)
    off = kkt.ml
    for m in kkt.sizes:
        blk = v[off:off + m * m].reshape(m, m, -1, order="F")
        low = np.tril(np.ones((m, m)))[:, :, None] * blk
        blk = low + np.transpose(low, (1, 0, 2)) * (1 - np.eye(m))[
            :, :, None]
        v[off:off + m * m] = blk.reshape(m * m, -1, order="F").reshape(
            v[off:off + m * m].shape)
        off += m * m
    return v


def scaled(v, W, kkt):
    """W^-T v by CVXOPT's scale(), 's' blocks symmetrised."""
    M = matrix(np.asarray(v, dtype=float))
    misc.scale(M, W, trans="T", inverse="I")
    return symmetrised(np.array(M), kkt)


def captured_kkt(prog, iterations):
    """The KKT solver and a deep copy of the scaling W of its last
    factorisation, after `iterations` interior-point iterations."""
    seen = []
    orig = cvxopt_kkt.SparseLmiKkt.__call__

    def spy(self, W):
        seen.append((self, copy.deepcopy(W)))
        return orig(self, W)

    cvxopt_kkt.SparseLmiKkt.__call__ = spy
    try:
        solve_with_cvxopt(prog, {"maxiters": iterations})
    finally:
        cvxopt_kkt.SparseLmiKkt.__call__ = orig
    return seen[-1]


def qr_endgame():
    """The two-oscillator H-inf LMIs' KKT solver at iteration 6 switched
    to its QR endgame: ``(kkt, W, f, bx, bz, ux_ref, wuz_ref)`` with
    ``f = kkt(W)`` and the dense reference of :func:`dense_reference`."""
    kkt, W = captured_kkt(hinf_program(), 6)
    bx, bz, ux_ref, wuz_ref = dense_reference(kkt, W)
    kkt.switched = True  # the QR endgame from here on
    return kkt, W, kkt(W), bx, bz, ux_ref, wuz_ref


def dense_reference(kkt, W):
    """A random right-hand side ``(bx, bz)`` (``bz`` symmetric in the 's'
    blocks) and the KKT solution ``(ux, W uz)`` by a dense numpy solve of
    the normal equations ``H = B^T B``, ``B = W^-T G``."""
    G = sp.vstack([kkt.G_l, kkt.G_S]).tocsr()
    n = G.shape[1]
    B = scaled(G.toarray(), W, kkt)  # W^-T G, 's' blocks symmetric
    # The trace inner product on the full storage is the plain dot product
    # of full symmetric vectors.
    H = B.T @ B
    rng = np.random.default_rng(0)
    bx = rng.normal(size=n)
    bz = rng.normal(size=G.shape[0])
    off = kkt.ml
    for m in kkt.sizes:
        Z = bz[off:off + m * m].reshape(m, m)
        bz[off:off + m * m] = (Z + Z.T).ravel()
        off += m * m
    bzs = scaled(bz.reshape(-1, 1), W, kkt).ravel()
    ux_ref = np.linalg.solve(H, bx + B.T @ bzs)
    return bx, bz, ux_ref, B @ ux_ref - bzs


def hinf_program():
    from drake_sparse.lmi.formulations import build_lmi_problem

    p = build_lmi_problem(two_oscillators(damping=0.1), norm="hinf",
                          gamma0=2.0, gamma_ub=50.0, formulation="vertices")
    return p.to_program()[0]
