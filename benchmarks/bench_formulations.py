"""Vertex against multiplier formulation on the LPV wing, side by side.

For each number of bars N (p = N parameters): the smallest feasible gamma0
of both formulations (``minimum_gamma0``) and their ratio, and one
H-infinity solve at a common gamma0 (``solve_sparse_lmi``, all actuators,
scheduled W): solver time, program size, objective, and the time ratio.
The full conservatism and scaling tables (sparse sets, design times, large
N) are ``benchmarks/bench_scaling.py``'s.

Run from the repository root::

    python3 benchmarks/bench_formulations.py --num-bars 2 3 4 5

The machine's load changes the absolute times; compare the ratios.
"""

import argparse
import time

from drake_sparse.lmi.gamma0 import minimum_gamma0
from drake_sparse.lmi.synthesis import solve_sparse_lmi
from drake_sparse.wing.lpv import wing_lpv_model
from drake_sparse.wing.plant import WingParams

_FORMS = ("vertices", "multiplier")


def main():
    parser = argparse.ArgumentParser(
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--num-bars", type=int, nargs="+",
                        default=[2, 3, 4, 5])
    parser.add_argument("--norms", default="hinf,h2",
                        help="comma-separated norms of the gamma0 rows")
    parser.add_argument("--gamma0", type=float, default=0.3,
                        help="H-infinity bound of the timed solve")
    parser.add_argument("--gamma-ub", type=float, default=196.0)
    parser.add_argument("--solver", default=None,
                        help="SDP solver (default: the library's)")
    args = parser.parse_args()
    kw = {} if args.solver is None else {"solver": args.solver}
    print(f"{'N':>3s} {'norm':>4s} {'min gamma0 vert':>15s} "
          f"{'min gamma0 mult':>15s} {'ratio':>6s}")
    rows = []
    for n in args.num_bars:
        model = wing_lpv_model(WingParams(num_bars=n))
        for norm in args.norms.split(","):
            g = [minimum_gamma0(model, norm=norm, gamma_ub=args.gamma_ub,
                                formulation=f, **kw) for f in _FORMS]
            print(f"{n:3d} {norm:>4s} {g[0]:15.5f} {g[1]:15.5f} "
                  f"{g[1] / g[0]:6.3f}", flush=True)
        sols = []
        for f in _FORMS:
            t0 = time.perf_counter()
            sol = solve_sparse_lmi(model, norm="hinf", gamma0=args.gamma0,
                                   gamma_ub=args.gamma_ub, formulation=f,
                                   **kw)
            sols.append((sol, time.perf_counter() - t0))
        rows.append((n, sols))
    print(f"\nH-infinity solve at gamma0 = {args.gamma0:g}, gamma_ub = "
          f"{args.gamma_ub:g}, all actuators, scheduled W:")
    print(f"{'N':>3s} {'form':>10s} {'vars':>6s} {'LMIs':>5s} "
          f"{'solver [s]':>10s} {'wall [s]':>9s} {'objective':>10s}")
    for n, sols in rows:
        for f, (sol, wall) in zip(_FORMS, sols, strict=True):
            print(f"{n:3d} {f:>10s} {sol.num_variables:6d} "
                  f"{sol.num_lmi_constraints:5d} {sol.solver_time:10.2f} "
                  f"{wall:9.2f} {sol.objective:10.4f}")
        (sv, wv), (sm, wm) = sols
        print(f"{n:3d} {'ratio m/v':>10s} {'':6s} {'':5s} "
              f"{sm.solver_time / sv.solver_time:10.3f} {wm / wv:9.3f} "
              f"{sm.objective / sv.objective:10.3f}")


if __name__ == "__main__":
    main()
