"""Times LMI synthesis solves: drake_sparse against CVXPY, same process.

Cases (``--cases``, default all three):

- ``paper``: Theorem 1 (H-infinity) on the 5-bar wing's quasi-LPV model (32
  vertices, scheduled W(rho), 360 decision variables) with the paper's
  gamma0 = 0.15 and sqrt(gamma_UB) = 14 (gamma_UB = 196), regulated output
  z = [q; v; control_weight * u];
- ``h2-u``: Theorem 2 (H2) on the 10-bar LTI wing (20 states, 10
  actuators) with the control in z (control_weight 0.1), gamma0 = 1.5
  (the minimum is 1.011), gamma_UB = 196;
- ``large``: Theorem 1 on the same 10-bar LTI wing, gamma0 = 0.3.

- ``multiplier8``: Theorem 1 on the 8-bar LPV wing in the multiplier
  formulation (8 parameters: 256 vertices for the vertex form), gamma0 = 1.

Every backend hands the problem to Clarabel (CVXOPT where named), one
after the other, ``--repeats`` times each:

- drake: ``drake_sparse.lmi.synthesis.solve_sparse_lmi`` (MathematicalProgram,
  compact LMIs, the exact reductions described in that module) as a user
  calls it: solver ``"auto"`` (``drake_sparse.solvers.registry.AUTO_SOLVERS``;
  now CVXOPT's conelp with the sparse Schur-complement KKT solver,
  ``drake_sparse.solvers.cvxopt_solver``); the ratios are this backend's;
- drake-clarabel: the same, solver ``"clarabel"``: the pip Clarabel with
  faer via ``drake_sparse.solvers.clarabel_solver``;
- drake-cvxopt (on request, ``--backends``): solver ``"cvxopt"`` named;
- drake-qdldl: the same program through Drake's bundled ClarabelSolver
  (``solver="clarabel-drake"``, qdldl);
- cvxpy-h2 (``h2-u`` only): Theorem 2's LMIs written plainly in CVXPY
  (``cvxpy_theorem2.py``) with the same margins;
- cvxpy-paper: Theorem 1 as the paper writes it (He form), in CVXPY: the
  full bounded-real LMI, the Gramian bound, X > 0 and the per-actuator
  blocks, each at every vertex, with the same strictness margins;
- cvxpy-reduced: CVXPY given the same reduced LMIs and Clarabel settings as
  drake_sparse (to separate what the formulation buys from what the
  modelling layer costs);
- cvxpy-reduced-qdldl: the same, with Clarabel's qdldl linear solver, the
  only one Drake 1.51's ClarabelSolver uses (CVXPY's Clarabel defaults to
  the supernodal faer);
- cvxpy-same, cvxpy-same-cvxopt: drake_sparse's own program (any
  formulation; ``cvxpy_same_lmis.py``) stated in CVXPY, solved by Clarabel
  (drake_sparse's settings) or by CVXOPT (CVXPY's CVXOPT interface, its
  default KKT solver).

- drake-kept, cvxpy-same-kept (``paper`` and ``multiplier8`` by
  default): a solve on a program built (and solved) before the timing,
  as every reweighting solve after the first is: drake (solver
  ``"auto"``) solving its kept program with the cost given again
  (``drake_sparse.lmi.solve.ProgramCache``), CVXPY (Clarabel, as
  cvxpy-same) its compiled program with the cost a DPP parameter. The
  weights are the equal ones of the cold solve, so the iterations are the
  cold solve's and the difference is the build alone (new weights change
  the iterations: the 5-bar case's first reweighting, ``1 / (1e-3 +
  gamma_i)``, needs a second state scaling, fresh or kept alike). The
  ratio drake-kept / best CVXPY form is printed too.

Reported per backend: the median time inside Clarabel and in all (building
the problem and, for drake_sparse, checking the answer included), the
iteration count, Clarabel's status, and the ratios drake / each CVXPY form
and drake / the best (fastest converged) CVXPY form. With
``--design`` it also times the whole reweighted design
(``drake_sparse.sparsity.reweighting.design_sparse_actuators``, certification
included) against the same reweighting loop written with CVXPY (a DPP
parameter for the weights, so CVXPY compiles once). With ``--ablation`` it
times drake_sparse's formulation with its exact reductions switched on one
at a time (what each step buys).

The machine's load changes the absolute times; compare the medians of one
run. ``--design`` and ``--ablation`` use the ``paper`` case.
"""

import argparse
import statistics
import time

import cvxpy as cp
import numpy as np
from cvxpy_same_lmis import time_cvxpy_same, time_cvxpy_same_kept
from cvxpy_theorem1 import CvxpyTheorem1, cvxpy_design
from cvxpy_theorem2 import CvxpyTheorem2

from drake_sparse.lmi import synthesis
from drake_sparse.lmi.formulations import build_lmi_problem
from drake_sparse.lmi.solve import ProgramCache, Reductions
from drake_sparse.wing.lpv import OutputWeights, wing_lpv_model, wing_lti_model
from drake_sparse.wing.plant import WingParams

_CVXPY_BACKENDS = ("cvxpy-paper", "cvxpy-paper-noncompact", "cvxpy-reduced",
                   "cvxpy-reduced-qdldl")


def _time_drake(model, gamma0, gamma_ub, norm="hinf", solver="clarabel",
                formulation="vertices", kept=False):
    programs, weights = None, None
    if kept:
        # As a reweighting solve: the program built (and solved) before
        # the timing, solved again with a cost (the same weights, so the
        # same iterations: the difference is the build).
        weights = np.ones(model.nu)
        programs = ProgramCache()
        synthesis.solve_sparse_lmi(model, norm=norm, gamma0=gamma0,
                                   gamma_ub=gamma_ub, solver=solver,
                                   formulation=formulation,
                                   programs=programs)
    t0, c0 = time.perf_counter(), time.process_time()
    sol = synthesis.solve_sparse_lmi(model, norm=norm, gamma0=gamma0,
                                     gamma_ub=gamma_ub, solver=solver,
                                     formulation=formulation,
                                     weights=weights, programs=programs)
    total, cpu = time.perf_counter() - t0, time.process_time() - c0
    if programs is not None:
        assert programs.hits == 1  # (the kept program was solved)
    return dict(total=total, cpu=cpu, solver=sol.solver_time,
                iters=sol.iterations,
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


def _time_cvxpy_h2(model, gamma0, gamma_ub):
    """Theorem 2 written plainly in CVXPY, drake_sparse's margin (the one of
    the unreduced form, every LMI the same delta)."""
    t0 = time.perf_counter()
    plain = Reductions(eliminate_w=False, drop_implied=False,
                                 gram=False, h2_congruence=False)
    problem = build_lmi_problem(
        model, norm="h2", gamma0=gamma0, gamma_ub=gamma_ub,
        reductions=plain)
    delta = max(lmi.delta for lmi in problem.lmis)
    prob = CvxpyTheorem2(model, gamma0=gamma0, gamma_ub=gamma_ub,
                         delta=delta)
    spent = 0.0
    try:
        gam, status, stime, iters = prob.solve(
            chordal_decomposition_compact=False)
    except cp.error.SolverError:
        # faer fails on this program (as it does on drake_sparse's, which
        # then re-solves with qdldl): the same fallback, times summed.
        st = prob.problem.solver_stats
        spent = st.solve_time if st and st.solve_time else 0.0
        try:
            gam, status, stime, iters = prob.solve(
                chordal_decomposition_compact=False,
                direct_solve_method="qdldl")
            status = f"{status} (qdldl, after faer failed)"
            stime += spent
        except cp.error.SolverError as e:
            gam, status, stime, iters = np.full(model.nu, np.nan), str(e), \
                float("nan"), None
    total = time.perf_counter() - t0
    nvars = sum(v.size for v in prob.problem.variables())
    return dict(total=total, solver=stime, iters=iters, status=status,
                nvars=nvars, nlmi=len(prob.problem.constraints),
                objective=float(np.nansum(gam)), gammas=gam, scaling=1.0)


# Ablation: drake_sparse's formulation with its exact reductions switched on
# one at a time (Reductions), one Clarabel solve each, no retry.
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
        reductions = Reductions(**red)
        rows = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            problem = build_lmi_problem(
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
    vals = [r[key] for r in rows if r.get(key) is not None]
    return statistics.median(vals) if vals else float("nan")


# The benchmark cases: (norm, gamma0, model builder, backends).
_CASES = {
    "paper": ("hinf", 0.15, "lpv5",
              ("drake", "drake-clarabel", "drake-qdldl") + _CVXPY_BACKENDS
              + ("cvxpy-same", "cvxpy-same-cvxopt", "drake-kept",
                 "cvxpy-same-kept")),
    "h2-u": ("h2", 1.5, "lti10", ("drake", "drake-clarabel", "drake-qdldl",
                                  "cvxpy-h2", "cvxpy-same",
                                  "cvxpy-same-cvxopt")),
    "large": ("hinf", 0.3, "lti10",
              ("drake", "drake-clarabel", "drake-qdldl", "cvxpy-reduced",
               "cvxpy-same", "cvxpy-same-cvxopt")),
    "multiplier8": ("hinf", 1.0, "lpv8",
                    ("drake", "drake-clarabel", "cvxpy-same",
                     "cvxpy-same-cvxopt", "drake-kept",
                     "cvxpy-same-kept")),
}

# The formulation of each model kind's program (the vertex form else).
_FORMULATION = {"lpv8": "multiplier"}


def _model(kind, args):
    weights = OutputWeights(control_weight=args.control_weight)
    if kind == "lpv5":
        return wing_lpv_model(max_angle=args.max_angle, weights=weights)
    if kind == "lpv8":
        return wing_lpv_model(WingParams(num_bars=8),
                              max_angle=args.max_angle, weights=weights)
    return wing_lti_model(WingParams(num_bars=10), weights=weights)


def _run_backend(b, model, norm, gamma0, gamma_ub, formulation):
    if b == "drake-kept":
        return _time_drake(model, gamma0, gamma_ub, norm, "auto",
                           formulation, kept=True)
    if b == "cvxpy-same-kept":
        return time_cvxpy_same_kept(
            model, norm=norm, gamma0=gamma0, gamma_ub=gamma_ub,
            formulation=formulation)
    if b in ("drake", "drake-clarabel", "drake-cvxopt", "drake-qdldl"):
        solver = {"drake": "auto", "drake-clarabel": "clarabel",
                  "drake-cvxopt": "cvxopt",
                  "drake-qdldl": "clarabel-drake"}[b]
        return _time_drake(model, gamma0, gamma_ub, norm, solver,
                           formulation)
    if b in ("cvxpy-same", "cvxpy-same-cvxopt"):
        return time_cvxpy_same(
            model, norm=norm, gamma0=gamma0, gamma_ub=gamma_ub,
            formulation=formulation,
            solver="cvxopt" if b.endswith("cvxopt") else "clarabel")
    if b == "cvxpy-h2":
        return _time_cvxpy_h2(model, gamma0, gamma_ub)
    return _time_cvxpy(model, gamma0, gamma_ub,
                       reduced=b.startswith("cvxpy-reduced"),
                       qdldl=(b == "cvxpy-reduced-qdldl"),
                       noncompact=(b == "cvxpy-paper-noncompact"))


def _converged(rows):
    return all(str(r["status"]).lower().startswith(("optimal", "solved"))
               for r in rows)


def _run_case(name, args, gamma0=None):
    norm, g0, kind, backends = _CASES[name]
    if gamma0 is not None:
        g0 = gamma0
    if args.backends:
        # The case's backends asked for, and any drake_sparse solver.
        backends = [b for b in args.backends
                    if b in backends or b.startswith("drake")]
    model = _model(kind, args)
    print(f"\n=== case {name}: {model} ({len(model.vertices())} vertices), "
          f"{norm}, gamma0 = {g0:g}, gamma_ub = {args.gamma_ub:g}",
          flush=True)
    runs = {b: [] for b in backends}
    formulation = _FORMULATION.get(kind, "vertices")
    for k in range(args.repeats):
        for b in backends:
            r = _run_backend(b, model, norm, g0, args.gamma_ub,
                             formulation)
            runs[b].append(r)
            print(f"  run {k}: {b:22s} total {r['total']:7.2f} s  CPU "
                  f"{r.get('cpu', float('nan')):7.2f} s  in "
                  f"the solver {r['solver']:7.2f} s  iterations {r['iters']}  "
                  f"{r['status']}  objective {r['objective']:.6g}",
                  flush=True)
    print(f"medians over {args.repeats} runs ({name}):")
    print(f"  {'backend':22s} {'total [s]':>10s} {'CPU [s]':>8s} "
          f"{'solver [s]':>13s} "
          f"{'iters':>6s} {'variables':>10s} {'constraints':>12s}")
    for b, rows in runs.items():
        print(f"  {b:22s} {_median(rows, 'total'):10.2f} "
              f"{_median(rows, 'cpu'):8.2f} "
              f"{_median(rows, 'solver'):13.2f} {rows[0]['iters']!s:>6s} "
              f"{rows[0]['nvars']:10d} {rows[0]['nlmi']:12d}")
    cvx = [b for b in runs if b.startswith("cvxpy")
           and not b.endswith("-kept")]
    if "drake" in runs:
        _print_ratios("drake", runs, ["drake-qdldl"] + cvx)
    if "drake-kept" in runs:
        _print_ratios("drake-kept", runs, [
            b for b in runs if b.startswith("cvxpy")])
    return model


def _print_ratios(me, runs, others):
    """Ratios of backend ``me``'s medians to each other backend's."""
    d = runs[me]
    for b in others:
        if b in runs:
            c = runs[b]
            print(f"  ratio {me} / {b}: total "
                  f"{_median(d, 'total') / _median(c, 'total'):.2f}, in "
                  f"the solver "
                  f"{_median(d, 'solver') / _median(c, 'solver'):.2f}"
                  + ("" if _converged(c) else "  (did not converge)"))
    ok = [b for b in others if b.startswith("cvxpy") and b in runs
          and _converged(runs[b])]
    if ok:
        best = min(ok, key=lambda b: _median(runs[b], "total"))
        print(f"  ratio {me} / best CVXPY form ({best}): total "
              f"{_median(d, 'total') / _median(runs[best], 'total'):.2f}, "
              f"CPU {_median(d, 'cpu') / _median(runs[best], 'cpu'):.2f}")


def main():
    parser = argparse.ArgumentParser(
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--repeats", type=int, default=3,
                        help="solves per backend (default 3)")
    parser.add_argument("--cases", default=",".join(_CASES),
                        help="comma-separated subset of "
                        + ", ".join(_CASES))
    parser.add_argument("--gamma0", type=float, default=None,
                        help="override the paper case's bound (0.15)")
    parser.add_argument("--gamma-ub", type=float, default=196.0,
                        help="gamma_UB (default 196 = 14**2)")
    parser.add_argument("--control-weight", type=float, default=0.1,
                        help="weight of u in z (default 0.1)")
    parser.add_argument("--max-angle", type=float, default=0.5,
                        help="largest joint angle of the box [rad]")
    parser.add_argument("--backends", default=None,
                        help="comma-separated subset of drake, drake-clarabel, "
                        "drake-cvxopt, drake-kept, cvxpy-same-kept, "
                        "drake-qdldl, cvxpy-same, cvxpy-same-cvxopt, "
                        "cvxpy-h2, " + ", ".join(_CVXPY_BACKENDS)
                        + " (default: each case's)")
    parser.add_argument("--design", action="store_true",
                        help="also time the whole reweighted design")
    parser.add_argument("--ablation", action="store_true",
                        help="also time drake_sparse with its reductions "
                        "switched on one at a time")
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    cases = [c.strip() for c in args.cases.split(",") if c.strip()]
    bad = [c for c in cases if c not in _CASES]
    if bad:
        parser.error(f"unknown case(s) {bad}; choose from {list(_CASES)}")
    if args.backends is not None:
        args.backends = [b.strip() for b in args.backends.split(",")]
    model = None
    for c in cases:
        m = _run_case(c, args, args.gamma0 if c == "paper" else None)
        if c == "paper":
            model = m
    args.gamma0 = _CASES["paper"][1] if args.gamma0 is None else args.gamma0
    if (args.ablation or args.design) and model is None:
        model = _model("lpv5", args)
    if args.ablation:
        _ablation(model, args.gamma0, args.gamma_ub, args.repeats)
    if args.design:
        from drake_sparse.sparsity.reweighting import design_sparse_actuators

        print("\nreweighted design (eps 1e-3, max 10 iterations):")
        t0 = time.perf_counter()
        design = design_sparse_actuators(
            model, norm="hinf", gamma0=args.gamma0, gamma_ub=args.gamma_ub,
            progress=None, polish=False, exact=False,
        )
        t_drake = time.perf_counter() - t0
        s = design.solver_stats
        print(f"  drake: {s['num_solves']} solves, {t_drake:.1f} s in all "
              f"(solves {s['total_solve_time']:.1f} s), actuators "
              f"{design.actuators}")
        t0 = time.perf_counter()
        n, stime, keep = cvxpy_design(model, args.gamma0, args.gamma_ub)
        t_cvx = time.perf_counter() - t0
        print(f"  cvxpy-paper-noncompact: {n} solves, {t_cvx:.1f} s in all "
              f"(Clarabel {stime:.1f} s), actuators {keep}")
        print(f"  ratio drake / cvxpy-paper-noncompact (in all): "
              f"{t_drake / t_cvx:.2f}")


if __name__ == "__main__":
    main()
