"""drake_sparse's LMI program, any formulation, written in CVXPY.

:class:`CvxpySameLmis` takes the :class:`drake_sparse.lmi.solve.LmiProblem`
that drake_sparse builds (vertex or multiplier form) and states the same
program in CVXPY: one vector variable, each imposed LMI
``M(v) <= -delta I`` with the same margin, the same bounds
``0 <= gamma_i <= gamma_ub``, linear inequalities and cost. CVXPY then hands
it to Clarabel or CVXOPT (``benchmarks/bench_synthesis.py``: "cvxpy-same",
"cvxpy-same-cvxopt"), so a comparison with drake_sparse's solvers measures
the solver and its interface, not the formulation.
"""

import time

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from drake_sparse.lmi.formulations import build_lmi_problem


class CvxpySameLmis:
    """The LmiProblem ``problem`` as a CVXPY problem (see the module).

    With ``cost_parameter`` the cost vector is a CVXPY Parameter
    (``self.cost``, DPP): a new cost is solved without compiling again
    (CVXPY's reuse, against drake_sparse's kept program)."""

    def __init__(self, problem, cost_parameter=False):
        lay = problem.layout
        v = cp.Variable(lay.n)
        cons = []
        for lmi in problem.lmis:
            if not lmi.imposed:
                continue
            coef, const = lmi.M.coef, lmi.M.const
            m = const.shape[0]
            used = np.flatnonzero(np.any(coef != 0, axis=(1, 2)))
            A = sp.csr_matrix(coef[used].reshape(len(used), m * m).T)
            M = cp.reshape(A @ v[used] + const.ravel(), (m, m), order="C")
            cons.append(-(M + M.T) / 2 - lmi.delta * np.eye(m) >> 0)
        if lay.ns:
            cons += [v[lay.sgam] >= 0, v[lay.sgam] <= problem.gamma_ub]
        for _, a, b, d in problem.linear:
            cons.append(a @ v <= b - d)
        self.v, self.layout = v, lay
        self.cost = None
        if cost_parameter:
            self.cost = cp.Parameter(lay.n, value=problem.cost)
            self.problem = cp.Problem(cp.Minimize(self.cost @ v), cons)
        else:
            self.problem = cp.Problem(cp.Minimize(problem.cost @ v), cons)

    def solve(self, solver, **settings):
        """``(gammas, status, solver time, iterations)``."""
        self.problem.solve(solver=solver, **settings)
        gam = (np.full(self.layout.ns, np.nan) if self.v.value is None
               else np.asarray(self.v.value)[self.layout.sgam])
        st = self.problem.solver_stats
        return gam, self.problem.status, st.solve_time, st.num_iters


def _solve_or_status(prob, nu, args):
    """``prob.solve(**args)``, or NaN gammas and the error as the status
    when CVXPY's solver refuses."""
    try:
        return prob.solve(**args)
    except cp.error.SolverError as e:
        return np.full(nu, np.nan), str(e), None, None


def _row(prob, gam, status, stime, iters, total, cpu):
    """One timed solve's result row."""
    nvars = sum(x.size for x in prob.problem.variables())
    return dict(total=total, cpu=cpu, solver=stime, iters=iters,
                status=status, nvars=nvars,
                nlmi=len(prob.problem.constraints),
                objective=float(np.nansum(gam)), gammas=gam, scaling=1.0)


def time_cvxpy_same(model, *, norm, gamma0, gamma_ub, formulation, solver):
    """One timed solve of drake_sparse's program through CVXPY with
    ``solver`` ("clarabel": Clarabel with drake_sparse's settings, faer and
    the standard chordal decomposition; "cvxopt": CVXOPT's defaults)."""
    t0, c0 = time.perf_counter(), time.process_time()
    problem = build_lmi_problem(
        model, norm=norm, gamma0=gamma0, gamma_ub=gamma_ub,
        formulation=formulation)
    prob = CvxpySameLmis(problem)
    if solver == "clarabel":
        args = dict(solver=cp.CLARABEL, chordal_decomposition_compact=False)
    else:
        args = dict(solver=cp.CVXOPT)
    t1 = time.perf_counter()
    gam, status, stime, iters = _solve_or_status(prob, model.nu, args)
    total, cpu = time.perf_counter() - t0, time.process_time() - c0
    if stime is None:
        # CVXPY reports no solve time for CVXOPT: the solve call's time
        # (CVXPY's compilation included).
        stime = time.perf_counter() - t1
    return _row(prob, gam, status, stime, iters, total, cpu)


def time_cvxpy_same_kept(model, *, norm, gamma0, gamma_ub, formulation):
    """One timed re-solve of drake_sparse's program through CVXPY and
    Clarabel, the program compiled (and solved once) before the timing,
    the cost a DPP parameter given again: a reweighting solve with
    CVXPY's reuse (the same weights, so the same iterations)."""
    problem = build_lmi_problem(
        model, norm=norm, gamma0=gamma0, gamma_ub=gamma_ub,
        formulation=formulation)
    prob = CvxpySameLmis(problem, cost_parameter=True)
    args = dict(solver=cp.CLARABEL, chordal_decomposition_compact=False)
    prob.solve(**args)
    prob.cost.value = problem.cost.copy()
    t0, c0 = time.perf_counter(), time.process_time()
    gam, status, stime, iters = _solve_or_status(prob, model.nu, args)
    total, cpu = time.perf_counter() - t0, time.process_time() - c0
    return _row(prob, gam, status, stime, iters, total, cpu)
