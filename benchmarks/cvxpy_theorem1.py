"""Theorem 1 (H-infinity) written in CVXPY, for bench_synthesis.py.

The paper's LMIs at every vertex of the box (He form; ``reduced=True``:
the reductions of ``drake_sparse.lmi.synthesis``: the Schur-eliminated w
block, the implied Gramian bound and X > 0 dropped, the Gram form of the
actuator blocks), each strict inequality with the margin drake_sparse
gives the same LMI, solved by Clarabel; and the reweighting loop of
``drake_sparse.sparsity.reweighting`` written with it (a DPP parameter for the
weights, so CVXPY compiles once).
"""

import cvxpy as cp
import numpy as np
from cvxpy_theorem2 import neg_def

from drake_sparse.lmi.formulations import build_lmi_problem, lmi_margin_eps
from drake_sparse.lmi.solve import Reductions

# Same relative strictness margin as drake_sparse (times the largest data
# entry of the LMI).
_EPS = lmi_margin_eps("clarabel")


def _margins(model, gamma0, gamma_ub, reduced, actuators):
    """drake_sparse's LMI margins (by LMI name) for the same problem, so
    that both backends solve exactly the same LMIs."""
    reductions = Reductions() if reduced else Reductions(
        eliminate_w=False, drop_implied=False, gram=False)
    problem = build_lmi_problem(
        model, norm="hinf", gamma0=gamma0, gamma_ub=gamma_ub,
        actuators=actuators, reductions=reductions)
    return {lmi.name: lmi.delta for lmi in problem.lmis}


class CvxpyTheorem1:
    """Theorem 1 (H-infinity) in CVXPY, solved by Clarabel.

    Parameters
    ----------
    model : AffineLpvModel
    gamma0, gamma_ub : float
    reduced : bool
        False: the paper's LMIs verbatim. True: the reductions of
        drake_sparse.lmi.synthesis (Schur-eliminated w block, Gramian bound
        dropped for gamma0 <= 1, no explicit X > 0).
    actuators : list of int, optional
        Selected actuators (default all).
    """

    def __init__(self, model, *, gamma0, gamma_ub, reduced,
                 actuators=None):
        self.model = model
        nx, nu, nz, nw = model.nx, model.nu, model.nz, model.nw
        sel = list(range(nu)) if actuators is None else list(actuators)
        self.sel = sel
        p = model.num_params
        X = cp.Variable((nx, nx), symmetric=True)
        Wsel = [cp.Variable((len(sel), nx)) for _ in range(1 + p)]
        g = cp.Variable(len(sel))
        self.alpha = cp.Parameter(len(sel), nonneg=True,
                                  value=np.ones(len(sel)))
        # Rows of unselected actuators are zero: W = E Wsel.
        E = np.zeros((nu, len(sel)))
        E[sel, range(len(sel))] = 1.0
        delta = _margins(model, gamma0, gamma_ub, reduced, sel)
        cons = [g >= 0, g <= gamma_ub]
        if reduced and p:
            # [[-G_s, What_s], [*, -X]] < 0, What_s = row s of W_0..W_p.
            G = [cp.Variable((1 + p, 1 + p), symmetric=True)
                 for _ in sel]
            for s in range(len(sel)):
                What = cp.vstack([Wsel[j][s:s + 1, :] for j in range(1 + p)])
                P = cp.bmat([[-G[s], What], [What.T, -X]])
                cons.append(neg_def(P, delta[f"actuator {sel[s]} Gram LMI"]))
        for k, r in enumerate(model.vertices()):
            tag = f" at vertex {k}"
            m = model.evaluate(r)
            Ws = Wsel[0] + sum(r[j] * Wsel[1 + j] for j in range(p))
            W = E @ Ws
            AX = m.A @ X + m.Bu @ W
            He = AX + AX.T
            F = m.Cz @ X + m.Du @ W
            if reduced:
                BB = m.Bw @ m.Bw.T / gamma0
                L = cp.bmat([[He + BB, F.T], [F, -gamma0 * np.eye(nz)]])
                cons.append(neg_def(L, delta["bounded-real LMI" + tag]))
            else:
                L = cp.bmat([
                    [He, m.Bw, F.T],
                    [m.Bw.T, -gamma0 * np.eye(nw), m.Dw.T],
                    [F, m.Dw, -gamma0 * np.eye(nz)],
                ])
                cons.append(neg_def(L, delta["bounded-real LMI" + tag]))
            if not (reduced and gamma0 <= 1.0):
                BB1 = m.Bw @ m.Bw.T
                cons.append(neg_def(He + BB1, delta["Gramian bound" + tag]))
            for s in range(len(sel)):
                row = Ws[s:s + 1, :]
                if reduced and p:
                    # drake_sparse's Gram form: r^T G_s r < gamma_s.
                    rr = np.concatenate([[1.0], r])
                    cons.append(rr @ G[s] @ rr <= g[s] - _EPS)
                    continue
                P = cp.bmat([[cp.reshape(-g[s], (1, 1), order="C"), row],
                             [row.T, -X]])
                cons.append(neg_def(
                    P, delta.get(f"actuator {sel[s]} LMI" + tag,
                                 delta.get(f"actuator {sel[s]} LMI"))))
        if not reduced:
            cons.append(neg_def(-X, delta["X > 0"]))
        self.X, self.Wsel, self.g = X, Wsel, g
        self.problem = cp.Problem(cp.Minimize(self.alpha @ g), cons)

    def solve(self, alpha=None, **settings):
        """Solves; returns (gammas (nu,), status, solver time, iterations)."""
        if alpha is not None:
            self.alpha.value = np.asarray(alpha, dtype=float)
        self.problem.solve(solver=cp.CLARABEL, **settings)
        gam = np.zeros(self.model.nu)
        if self.g.value is not None:
            gam[self.sel] = self.g.value
        st = self.problem.solver_stats
        return gam, self.problem.status, st.solve_time, st.num_iters


def cvxpy_design(model, gamma0, gamma_ub, *, eps=1e-3, max_iterations=10,
                  tol=1e-3, prune_threshold=1e-3):
    """The reweighting loop of drake_sparse.sparsity.reweighting, in CVXPY (the
    paper's LMIs, Clarabel with the standard chordal decomposition).

    Same stopping rule (active set unchanged and relative change of Gamma
    below tol, or the cap), then one equal-weight re-solve on the kept
    actuators. Returns (number of solves, total solver time, kept).
    """
    prob = CvxpyTheorem1(model, gamma0=gamma0, gamma_ub=gamma_ub,
                         reduced=False)
    # Clarabel's default (compact) decomposition fails on this problem.
    settings = {"chordal_decomposition_compact": False}
    nu = model.nu
    alpha = np.ones(nu)
    prev = prev_active = None
    solves, stime = 0, 0.0
    g = None
    for _ in range(max_iterations):
        try:
            g, _, t, _ = prob.solve(alpha, **settings)
        except cp.error.SolverError:
            # Clarabel failed numerically; keep the last good iterate.
            solves += 1
            st = prob.problem.solver_stats
            stime += st.solve_time if st and st.solve_time else 0.0
            if g is None:
                raise
            break
        solves += 1
        stime += t
        active = [i for i in range(nu) if g[i] > prune_threshold]
        if prev is not None:
            change = np.max(np.abs(g - prev)) / max(np.max(np.abs(prev)),
                                                    1e-300)
            if active == prev_active and change < tol:
                break
        prev, prev_active = g.copy(), active
        alpha = 1.0 / (eps + g)
    keep = [i for i in range(nu) if g[i] > prune_threshold]
    final = CvxpyTheorem1(model, gamma0=gamma0, gamma_ub=gamma_ub,
                          reduced=False, actuators=keep)
    try:
        _, _, t, _ = final.solve(**settings)
        stime += t
    except cp.error.SolverError:
        pass
    solves += 1
    return solves, stime, keep
