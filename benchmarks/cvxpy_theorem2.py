"""Theorem 2 (H2) written plainly in CVXPY, for bench_synthesis.py.

The LMIs as the paper states them (He form, the corrections of
``drake_sparse.lmi.synthesis``): at every vertex of the box the output LMI
``[[-Z, Cz X + Du W], [*, -X]] < 0``, the Gramian bound
``He(A X + Bu W) + Bw Bw^T < 0`` and the per-actuator blocks
``[[-gamma_i, row_i(W)], [*, -X]] < 0``; ``tr(Z) < gamma0^2``, ``X > 0``,
``0 <= gamma_i <= gamma_UB``. Every strict inequality gets the margin
``delta`` that drake_sparse gives the same LMIs.
"""

import cvxpy as cp
import numpy as np


def neg_def(expr, delta):
    """``expr <= -delta I`` as a CVXPY PSD constraint."""
    return -expr - delta * np.eye(expr.shape[0]) >> 0


class CvxpyTheorem2:
    """Theorem 2 (H2) in CVXPY, solved by Clarabel.

    Parameters
    ----------
    model : AffineLpvModel
    gamma0, gamma_ub : float
    delta : float
        The strictness margin (drake_sparse's, for the same LMIs).
    """

    def __init__(self, model, *, gamma0, gamma_ub, delta):
        self.model = model
        nx, nu, nz = model.nx, model.nu, model.nz
        p = model.num_params if not model.is_lti else 0
        X = cp.Variable((nx, nx), symmetric=True)
        Z = cp.Variable((nz, nz), symmetric=True)
        Ws = [cp.Variable((nu, nx)) for _ in range(1 + p)]
        g = cp.Variable(nu)
        cons = [g >= 0, g <= gamma_ub, neg_def(-X, delta),
                cp.trace(Z) <= gamma0**2 - delta]
        verts = (model.rho_lower.reshape(1, -1) if model.is_lti
                 else model.vertices())
        for r in verts:
            m = model.evaluate(r)
            W = Ws[0] + sum(r[j] * Ws[1 + j] for j in range(p))
            F = m.Cz @ X + m.Du @ W
            cons.append(neg_def(cp.bmat([[-Z, F], [F.T, -X]]), delta))
            AX = m.A @ X + m.Bu @ W
            cons.append(neg_def(AX + AX.T + m.Bw @ m.Bw.T, delta))
            for i in range(nu):
                row = W[i:i + 1, :]
                cons.append(neg_def(cp.bmat([
                    [cp.reshape(-g[i], (1, 1), order="C"), row],
                    [row.T, -X]]), delta))
        self.g = g
        self.problem = cp.Problem(cp.Minimize(cp.sum(g)), cons)

    def solve(self, **settings):
        """Solves; returns (gammas (nu,), status, solver time, iterations)."""
        self.problem.solve(solver=cp.CLARABEL, **settings)
        gam = (np.full(self.model.nu, np.nan) if self.g.value is None
               else np.asarray(self.g.value))
        st = self.problem.solver_stats
        return gam, self.problem.status, st.solve_time, st.num_iters
