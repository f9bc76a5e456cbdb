"""Bounds on the 5-bar wing's X(rho) answers with all five rates bounded
(issue 20), where the vertex generation does not finish in an afternoon.

Every program on a working set of ``(rho, d rho/dt)`` vertices is a
relaxation of the full parameter-dependent program (fewer LMIs, the same
margin): its minimum gamma0 is a lower bound on the full program's, and
its infeasibility proves the full program infeasible. The constant X
(``X_j = 0``) is feasible for the full program, so the constant-X minimum
gamma0 is an upper bound (docs/lpv.md).

- ``min ROUNDS``: the vertex generation's rounds for the minimum gamma0
  (every actuator, H-infinity, sqrt(gamma_UB) = 14, ``|dq_j/dt| <= v``
  for v = 2 and 0.5 rad/s, ``nu_j = 2 (0.5 rad) v``), at most ROUNDS
  rounds, 16 violated vertices added per family and round: each round's
  gamma0 is a lower bound.
- ``two``: every 2-actuator set at gamma0 = 0.15 with v = 0.5 rad/s (the
  slowest rate: its feasible set contains the faster rates'), on the
  relaxation holding each rho vertex at one rate vertex: infeasible for
  all ten means no 2-actuator X(rho) design exists at any of these rates.

Prints one JSON line per solve and writes ``pdlf_wing_bounds_<what>.json``
in the current folder. Run from the repository root::

    python3 benchmarks/pdlf_wing_bounds.py two
    python3 benchmarks/pdlf_wing_bounds.py min 5
"""

import argparse
import itertools
import json
import time

import numpy as np

from drake_sparse.lmi.cuts import WorkingSet
from drake_sparse.lmi.pdlf import (
    PdlfCutsBuilder,
    pair_number,
    pdlf_vertex_violations,
)
from drake_sparse.lmi.solve import solve_with_retries
from drake_sparse.solvers.registry import merged_options
from drake_sparse.wing.lpv import wing_lpv_model

SOLVER = "cvxopt"


def _model(v):
    lpv = wing_lpv_model(max_angle=0.5)
    return lpv.with_scheduling(rate_bounds=[2 * 0.5 * v] * lpv.num_params)


def min_gamma0_rounds(v, rounds, per_round=16):
    m = _model(v)
    ws = WorkingSet(2 * m.num_params)
    build = PdlfCutsBuilder(
        m, working_set=ws, norm="hinf", gamma0=1.0, gamma_ub=14.0**2,
        alpha=np.ones(m.nu), selected=list(range(m.nu)), pw=m.num_params,
        minimise_gamma0=True)
    rows = []
    for r in range(rounds):
        c0 = time.process_time()
        att = solve_with_retries(build, SOLVER, merged_options(SOLVER, None))
        g = (float(att.v[att.problem.layout.ig]) if att.v is not None
             else None)
        found = pdlf_vertex_violations(att.problem, att.v) if att.ok else {}
        for f, worst in found.items():
            ws.add(f, [c for _, c in worst[:per_round]])
        rows.append(dict(
            v=v, round=r, lower_bound_gamma0=g, ok=att.ok,
            violated={f: len(w) for f, w in found.items()},
            working_set={f: len(ws.of(f)) for f in build.families},
            cpu=round(time.process_time() - c0, 1)))
        print(json.dumps(rows[-1]), flush=True)
        if att.ok and not found:
            break
    return rows


def two_actuator_sets(v):
    m = _model(v)
    p = m.num_params
    rows = []
    for S in itertools.combinations(range(m.nu), 2):
        ws = WorkingSet(2 * p)
        for f in ("performance", "gramian"):
            ws.add(f, [pair_number(k, k % 2**p, p) for k in range(2**p)])
        build = PdlfCutsBuilder(
            m, working_set=ws, norm="hinf", gamma0=0.15, gamma_ub=14.0**2,
            alpha=np.ones(2), selected=list(S), pw=p)
        c0 = time.process_time()
        att = solve_with_retries(build, SOLVER, merged_options(SOLVER, None),
                                 retries=False)
        rows.append(dict(v=v, actuators=list(S), status=att.status,
                         infeasible=bool(att.outcome.infeasible),
                         cpu=round(time.process_time() - c0, 1)))
        print(json.dumps(rows[-1]), flush=True)
    return rows


def main():
    parser = argparse.ArgumentParser(
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("what", choices=["min", "two"])
    parser.add_argument("rounds", type=int, nargs="?", default=5)
    args = parser.parse_args()
    if args.what == "min":
        out = [row for v in (2.0, 0.5)
               for row in min_gamma0_rounds(v, args.rounds)]
    else:
        out = two_actuator_sets(0.5)
    with open(f"pdlf_wing_bounds_{args.what}.json", "w",
              encoding="utf-8") as f:
        json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
