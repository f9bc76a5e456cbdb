"""Where one LMI solve's time goes, and what the kept program saves.

``phases``: single solves of the wing's program (``solve_sparse_lmi``,
solver ``"auto"``), each step timed by wrapping its function in process
time: building the LmiProblem, the MathematicalProgram, reading it into
conic form, the KKT solver's structure, CVXOPT's iterations, the numpy
check. ``design``: one reweighted design (no polish, no exact search)
with a program built per solve and with the kept program
(``drake_sparse.lmi.solve.ProgramCache``), one after the other, with the
maximum difference of the gammas of every solve. ``kept``: one program
built and solved ``--repeats`` times through one ProgramCache (equal
weights, so the same iterations): the first solve's time is a fresh
build's, the others the kept program's (run it under ``/usr/bin/time
-v`` for the peak memory).

    PYTHONPATH=. python3 benchmarks/profile_solve.py phases --num-bars 5
    PYTHONPATH=. python3 benchmarks/profile_solve.py phases --num-bars 12 \\
        --formulation multiplier --gamma0 1
    PYTHONPATH=. python3 benchmarks/profile_solve.py design --num-bars 5
    PYTHONPATH=. python3 benchmarks/profile_solve.py kept --num-bars 16 \
        --formulation multiplier --gamma0 1 --repeats 2
"""

import argparse
import functools
import statistics
import time

import cvxopt.solvers
import numpy as np

import drake_sparse.lmi.formulations as formulations
import drake_sparse.lmi.solve as lmi_solve
import drake_sparse.solvers.cvxopt_solver as cvxopt_solver
import drake_sparse.sparsity.reweighting as reweighting
from drake_sparse.lmi import synthesis
from drake_sparse.wing.lpv import OutputWeights, wing_lpv_model
from drake_sparse.wing.plant import WingParams

_STEPS = [
    (formulations, "build_vertex_problem", "build the LmiProblem"),
    (formulations, "build_multiplier_problem", "build the LmiProblem"),
    (lmi_solve, "_to_program", "the MathematicalProgram"),
    (cvxopt_solver, "read_program", "read_program"),
    (cvxopt_solver, "SparseLmiKkt", "the KKT structure"),
    (cvxopt.solvers, "conelp", "CVXOPT's iterations"),
    (lmi_solve, "_violations", "numpy check"),
]


def _phases(model, args):
    spent = {}

    def wrap(mod, name, label):
        f = getattr(mod, name)

        @functools.wraps(f)
        def timed(*a, **k):
            t = time.process_time()
            try:
                return f(*a, **k)
            finally:
                spent[label] = spent.get(label, 0.0) + (
                    time.process_time() - t)
        setattr(mod, name, timed)

    for mod, name, label in _STEPS:
        wrap(mod, name, label)
    rows = []
    for k in range(args.repeats):
        spent.clear()
        t0, w0 = time.process_time(), time.perf_counter()
        sol = synthesis.solve_sparse_lmi(
            model, norm="hinf", gamma0=args.gamma0, gamma_ub=args.gamma_ub,
            formulation=args.formulation)
        spent["all"] = time.process_time() - t0
        spent["wall"] = time.perf_counter() - w0
        rows.append(dict(spent))
        print(f"run {k}: {sol.iterations} iterations, {sol.status}, "
              + ", ".join(f"{key} {v:.3f}" for key, v in spent.items()),
              flush=True)
    print(f"medians of {args.repeats} [s CPU; wall last]:")
    for key in rows[0]:
        print(f"  {key:28s} {statistics.median(r[key] for r in rows):.3f}")


def _design(model, args):
    designs = {}
    orig = reweighting.ReweightRun.__init__
    for kept in (False, True):
        def init(self, *a, _kept=kept, **k):
            orig(self, *a, **k)
            if not _kept:
                self.programs = None  # a build per solve
        reweighting.ReweightRun.__init__ = init
        c0, w0 = time.process_time(), time.perf_counter()
        d = reweighting.design_sparse_actuators(
            model, norm="hinf", gamma0=args.gamma0, gamma_ub=args.gamma_ub,
            formulation=args.formulation, polish=False, exact=False)
        print(f"{'kept program' if kept else 'build per solve':16s}: "
              f"{d.solver_stats['num_solves']} solves, "
              f"{time.process_time() - c0:.2f} s CPU, "
              f"{time.perf_counter() - w0:.2f} s wall, set {d.actuators}",
              flush=True)
        designs[kept] = d
    reweighting.ReweightRun.__init__ = orig
    a, b = ([h.gammas for h in designs[k].history] for k in (False, True))
    if len(a) == len(b):
        print("max |gamma difference| over all solves: "
              f"{np.nanmax(np.abs(np.array(a) - np.array(b))):.3g}")
    else:
        print(f"different numbers of solves: {len(a)} and {len(b)}")


def _kept(model, args):
    programs = lmi_solve.ProgramCache()
    first = None
    for k in range(args.repeats):
        c0, w0 = time.process_time(), time.perf_counter()
        sol = synthesis.solve_sparse_lmi(
            model, norm="hinf", gamma0=args.gamma0, gamma_ub=args.gamma_ub,
            formulation=args.formulation, programs=programs)
        first = sol.gammas if first is None else first
        print(f"solve {k} ({'built' if k == 0 else 'kept'}): "
              f"{time.process_time() - c0:.2f} s CPU, "
              f"{time.perf_counter() - w0:.2f} s wall, {sol.iterations} "
              f"iterations, {sol.status}, max |gamma - first's| "
              f"{np.max(np.abs(sol.gammas - first)):.3g}", flush=True)


def main():
    parser = argparse.ArgumentParser(
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("mode", choices=["phases", "design", "kept"])
    parser.add_argument("--num-bars", type=int, default=5)
    parser.add_argument("--formulation", default="vertices")
    parser.add_argument("--gamma0", type=float, default=0.15)
    parser.add_argument("--gamma-ub", type=float, default=196.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--control-weight", type=float, default=None,
                        help="weight of u in z (phases: default 0.1, the "
                        "synthesis benchmark's; design, kept: none, z = x)")
    args = parser.parse_args()
    cw = args.control_weight
    if cw is None and args.mode == "phases":
        cw = 0.1
    kw = {} if cw is None else dict(
        weights=OutputWeights(control_weight=cw), max_angle=0.5)
    model = wing_lpv_model(WingParams(num_bars=args.num_bars), **kw)
    {"phases": _phases, "design": _design, "kept": _kept}[args.mode](
        model, args)


if __name__ == "__main__":
    main()
