"""Times the paper's H-infinity synthesis: drake_sparse against CVXPY.

The problem is Theorem 1 on the 5-bar wing's quasi-LPV model (32 vertices,
scheduled W(rho), 360 decision variables) with the paper's gamma0 = 0.15 and
sqrt(gamma_UB) = 14 (gamma_UB = 196), regulated output
z = [q; v; control_weight * u]. Both backends hand the problem to Clarabel in
the same process, one after the other, ``--repeats`` times each:

- drake: ``drake_sparse.synthesis.solve_sparse_lmi`` (MathematicalProgram,
  compact LMIs, the exact reductions described in that module);
- cvxpy-paper: Theorem 1 as the paper writes it (He form), in CVXPY: the
  full bounded-real LMI, the Gramian bound, X > 0 and the per-actuator
  blocks, each at every vertex, with the same strictness margins;
- cvxpy-reduced: CVXPY given the same reduced LMIs and Clarabel settings as
  drake_sparse (to separate what the formulation buys from what the
  modelling layer costs);
- cvxpy-reduced-qdldl: the same, with Clarabel's qdldl linear solver, the
  only one Drake 1.51's ClarabelSolver uses (CVXPY's Clarabel defaults to
  the supernodal faer).

Reported per backend: the median time inside Clarabel and in all (building
the problem and, for drake_sparse, checking the answer included), the
iteration count, Clarabel's status, and the ratio drake / cvxpy. With
``--design`` it also times the whole reweighted design
(``drake_sparse.reweighting.design_sparse_actuators``, certification
included) against the same reweighting loop written with CVXPY (a DPP
parameter for the weights, so CVXPY compiles once). With ``--ablation`` it
times drake_sparse's formulation with its exact reductions switched on one
at a time (what each step buys).

The machine's load changes the absolute times; compare the medians of one
run.
"""

import argparse
import statistics
import time

import cvxpy as cp
import numpy as np

from drake_sparse import synthesis
from drake_sparse.wing import OutputWeights, wing_lpv_model

# Same relative strictness margin as drake_sparse (times the largest data
# entry of the LMI).
_EPS = synthesis.lmi_margin_eps("clarabel")

_CVXPY_BACKENDS = ("cvxpy-paper", "cvxpy-paper-noncompact", "cvxpy-reduced",
                   "cvxpy-reduced-qdldl")


def _margins(model, gamma0, gamma_ub, reduced, actuators):
    """drake_sparse's LMI margins (by LMI name) for the same problem, so
    that both backends solve exactly the same LMIs."""
    reductions = synthesis.Reductions() if reduced else synthesis.Reductions(
        eliminate_w=False, drop_implied=False, gram=False)
    problem = synthesis.build_lmi_problem(
        model, norm="hinf", gamma0=gamma0, gamma_ub=gamma_ub,
        actuators=actuators, reductions=reductions)
    return {lmi.name: lmi.delta for lmi in problem.lmis}


def _neg_def(expr, delta):
    """``expr <= -delta I`` as a CVXPY PSD constraint."""
    return -expr - delta * np.eye(expr.shape[0]) >> 0


class CvxpyTheorem1:
    """Theorem 1 (H-infinity) in CVXPY, solved by Clarabel.

    Parameters
    ----------
    model : AffineLpvModel
    gamma0, gamma_ub : float
    reduced : bool
        False: the paper's LMIs verbatim. True: the reductions of
        drake_sparse.synthesis (Schur-eliminated w block, Gramian bound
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
                cons.append(_neg_def(P, delta[f"actuator {sel[s]} Gram LMI"]))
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
                cons.append(_neg_def(L, delta["bounded-real LMI" + tag]))
            else:
                L = cp.bmat([
                    [He, m.Bw, F.T],
                    [m.Bw.T, -gamma0 * np.eye(nw), m.Dw.T],
                    [F, m.Dw, -gamma0 * np.eye(nz)],
                ])
                cons.append(_neg_def(L, delta["bounded-real LMI" + tag]))
            if not (reduced and gamma0 <= 1.0):
                BB1 = m.Bw @ m.Bw.T
                cons.append(_neg_def(He + BB1, delta["Gramian bound" + tag]))
            for s in range(len(sel)):
                row = Ws[s:s + 1, :]
                if reduced and p:
                    # drake_sparse's Gram form: r^T G_s r < gamma_s.
                    rr = np.concatenate([[1.0], r])
                    cons.append(rr @ G[s] @ rr <= g[s] - _EPS)
                    continue
                P = cp.bmat([[cp.reshape(-g[s], (1, 1), order="C"), row],
                             [row.T, -X]])
                cons.append(_neg_def(
                    P, delta[f"actuator {sel[s]} LMI" + tag]))
        if not reduced:
            cons.append(_neg_def(-X, delta["X > 0"]))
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


def _time_drake(model, gamma0, gamma_ub):
    t0 = time.perf_counter()
    sol = synthesis.solve_sparse_lmi(model, norm="hinf", gamma0=gamma0,
                                     gamma_ub=gamma_ub)
    total = time.perf_counter() - t0
    return dict(total=total, solver=sol.solver_time, iters=sol.iterations,
                status=sol.status, nvars=sol.num_variables,
                nlmi=sol.num_lmi_constraints, objective=sol.objective,
                gammas=sol.gammas, scaling=sol.scaling)


def _time_cvxpy(model, gamma0, gamma_ub, reduced, qdldl=False,
                noncompact=False):
    t0 = time.perf_counter()
    prob = CvxpyTheorem1(model, gamma0=gamma0, gamma_ub=gamma_ub,
                         reduced=reduced)
    settings = ({"chordal_decomposition_compact": False}
                if reduced or noncompact else {})
    if qdldl:
        settings["direct_solve_method"] = "qdldl"
    try:
        gam, status, stime, iters = prob.solve(**settings)
    except cp.error.SolverError as e:
        gam, status, stime, iters = np.full(model.nu, np.nan), str(e), \
            float("nan"), None
        stats = prob.problem.solver_stats
        if stats is not None and stats.solve_time is not None:
            stime, iters = stats.solve_time, stats.num_iters
    total = time.perf_counter() - t0
    nvars = sum(v.size for v in prob.problem.variables())
    return dict(total=total, solver=stime, iters=iters, status=status,
                nvars=nvars, nlmi=len(prob.problem.constraints),
                objective=float(np.nansum(gam)), gammas=gam, scaling=1.0)


def _cvxpy_design(model, gamma0, gamma_ub, *, eps=1e-3, max_iterations=10,
                  tol=1e-3, prune_threshold=1e-3):
    """The reweighting loop of drake_sparse.reweighting, in CVXPY (the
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


# Ablation: drake_sparse's formulation with its exact reductions switched on
# one at a time (synthesis.Reductions), one Clarabel solve each, no retry.
_ABLATION = [
    ("paper LMIs, Clarabel defaults", dict(eliminate_w=False,
                                          drop_implied=False, gram=False),
     {}),
    ("paper LMIs, non-compact decomposition",
     dict(eliminate_w=False, drop_implied=False, gram=False),
     {"chordal_decomposition_compact": 0}),
    ("+ w block Schur-eliminated",
     dict(eliminate_w=True, drop_implied=False, gram=False),
     {"chordal_decomposition_compact": 0}),
    ("+ implied Gramian bound, X > 0 dropped",
     dict(eliminate_w=True, drop_implied=True, gram=False),
     {"chordal_decomposition_compact": 0}),
    ("+ Gram form of the actuator blocks",
     dict(eliminate_w=True, drop_implied=True, gram=True),
     {"chordal_decomposition_compact": 0}),
]


def _ablation(model, gamma0, gamma_ub, repeats):
    from pydrake.solvers import ClarabelSolver, SolverOptions

    solver = ClarabelSolver()
    print("\nablation (drake_sparse, one Clarabel solve each, no retries):")
    print(f"  {'formulation':40s} {'vars':>5s} {'LMIs':>5s} {'iters':>5s} "
          f"{'Clarabel [s]':>12s} {'total [s]':>9s}  status")
    for label, red, opts in _ABLATION:
        reductions = synthesis.Reductions(**red)
        rows = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            problem = synthesis.build_lmi_problem(
                model, norm="hinf", gamma0=gamma0, gamma_ub=gamma_ub,
                reductions=reductions)
            prog, v, count = problem.to_program()
            o = SolverOptions()
            for k, val in opts.items():
                o.SetOption(solver.solver_id(), k, val)
            result = solver.Solve(prog, None, o)
            d = result.get_solver_details()
            x = result.GetSolution(v)
            bad = problem.violations(x)
            rows.append(dict(total=time.perf_counter() - t0,
                             solver=d.solve_time, iters=d.iterations,
                             status=d.status + (
                                 f", {len(bad)} LMIs violated" if bad
                                 else ", LMIs hold")))
        print(f"  {label:40s} {prog.num_vars():5d} {count:5d} "
              f"{rows[0]['iters']:5d} {_median(rows, 'solver'):12.2f} "
              f"{_median(rows, 'total'):9.2f}  {rows[0]['status']}",
              flush=True)


def _median(rows, key):
    vals = [r[key] for r in rows if r[key] is not None]
    return statistics.median(vals) if vals else float("nan")


def main():
    parser = argparse.ArgumentParser(
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--repeats", type=int, default=3,
                        help="solves per backend (default 3)")
    parser.add_argument("--gamma0", type=float, default=0.15,
                        help="H-infinity bound (default 0.15, the paper's)")
    parser.add_argument("--gamma-ub", type=float, default=196.0,
                        help="gamma_UB (default 196 = 14**2)")
    parser.add_argument("--control-weight", type=float, default=0.1,
                        help="weight of u in z (default 0.1)")
    parser.add_argument("--max-angle", type=float, default=0.5,
                        help="largest joint angle of the box [rad]")
    parser.add_argument("--backends",
                        default=",".join(("drake",) + _CVXPY_BACKENDS),
                        help="comma-separated subset of drake, "
                        + ", ".join(_CVXPY_BACKENDS))
    parser.add_argument("--design", action="store_true",
                        help="also time the whole reweighted design")
    parser.add_argument("--ablation", action="store_true",
                        help="also time drake_sparse with its reductions "
                        "switched on one at a time")
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    backends = [b.strip() for b in args.backends.split(",") if b.strip()]
    model = wing_lpv_model(
        max_angle=args.max_angle,
        weights=OutputWeights(control_weight=args.control_weight),
    )
    print(f"model: {model} ({len(model.vertices())} vertices), hinf, "
          f"gamma0 = {args.gamma0:g}, gamma_ub = {args.gamma_ub:g}, "
          f"scheduled W")
    runs = {b: [] for b in backends}
    for k in range(args.repeats):
        for b in backends:
            if b == "drake":
                r = _time_drake(model, args.gamma0, args.gamma_ub)
            elif b in _CVXPY_BACKENDS:
                r = _time_cvxpy(model, args.gamma0, args.gamma_ub,
                                reduced=b.startswith("cvxpy-reduced"),
                                qdldl=(b == "cvxpy-reduced-qdldl"),
                                noncompact=(b == "cvxpy-paper-noncompact"))
            else:
                parser.error(f"unknown backend {b!r}")
            runs[b].append(r)
            print(f"  run {k}: {b:14s} total {r['total']:7.2f} s  in "
                  f"Clarabel {r['solver']:7.2f} s  iterations {r['iters']}  "
                  f"{r['status']}  objective {r['objective']:.6g}",
                  flush=True)
    print("\nmedians over", args.repeats, "runs:")
    print(f"  {'backend':14s} {'total [s]':>10s} {'Clarabel [s]':>13s} "
          f"{'iters':>6s} {'variables':>10s} {'constraints':>12s}")
    for b, rows in runs.items():
        print(f"  {b:14s} {_median(rows, 'total'):10.2f} "
              f"{_median(rows, 'solver'):13.2f} {rows[0]['iters']!s:>6s} "
              f"{rows[0]['nvars']:10d} {rows[0]['nlmi']:12d}")
    if "drake" in runs:
        d = runs["drake"]
        for b in _CVXPY_BACKENDS:
            if b in runs:
                c = runs[b]
                print(f"  ratio drake / {b}: total "
                      f"{_median(d, 'total') / _median(c, 'total'):.2f}, in "
                      f"Clarabel "
                      f"{_median(d, 'solver') / _median(c, 'solver'):.2f}")
    if args.ablation:
        _ablation(model, args.gamma0, args.gamma_ub, args.repeats)
    if args.design:
        from drake_sparse.reweighting import design_sparse_actuators

        print("\nreweighted design (eps 1e-3, max 10 iterations):")
        t0 = time.perf_counter()
        design = design_sparse_actuators(
            model, norm="hinf", gamma0=args.gamma0, gamma_ub=args.gamma_ub,
            progress=None,
        )
        t_drake = time.perf_counter() - t0
        s = design.solver_stats
        print(f"  drake: {s['num_solves']} solves, {t_drake:.1f} s in all "
              f"(solves {s['total_solve_time']:.1f} s), actuators "
              f"{design.actuators}")
        t0 = time.perf_counter()
        n, stime, keep = _cvxpy_design(model, args.gamma0, args.gamma_ub)
        t_cvx = time.perf_counter() - t0
        print(f"  cvxpy-paper-noncompact: {n} solves, {t_cvx:.1f} s in all "
              f"(Clarabel {stime:.1f} s), actuators {keep}")
        print(f"  ratio drake / cvxpy-paper-noncompact (in all): "
              f"{t_drake / t_cvx:.2f}")


if __name__ == "__main__":
    main()
