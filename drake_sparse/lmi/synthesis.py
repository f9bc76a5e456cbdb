"""Theorems 1 and 2 as LMIs in Drake's MathematicalProgram.

This is the "LMI synthesis" stage of the pipeline. For an
:class:`~drake_sparse.model.lpv.AffineLpvModel` over its parameter box it
finds a state feedback ``u = K(rho) x`` with ``K(rho) = W(rho) X^-1`` that
meets a closed-loop H-infinity (Theorem 1) or H2 (Theorem 2) bound
``gamma0`` from ``w`` to ``z`` while minimising the weighted l1 norm
``alpha^T Gamma`` of the per-actuator bounds ``||G_{w -> u_i}||_H2 <
sqrt(gamma_i)``.

The public entry points are here (:func:`solve_sparse_lmi`, and
:func:`minimum_gamma0`, :func:`minimum_gamma0_design`,
:class:`LmiSolution` re-exported); the work is split by job:
:mod:`drake_sparse.lmi.algebra` (affine matrix functions, block assembly),
:mod:`drake_sparse.lmi.vertex` (the LMIs at the ``2**p`` vertices),
:mod:`drake_sparse.lmi.solve` (to MathematicalProgram, solver options, the
numpy check of every LMI at the returned point, retries),
:mod:`drake_sparse.lmi.solution` (the solution type),
:mod:`drake_sparse.lmi.gamma0` (the smallest achievable ``gamma0``),
:mod:`drake_sparse.lmi.gamma0` (too loose a ``gamma0``) and
:mod:`drake_sparse.common.errors`.

Conventions and corrections to the paper:

- ``He(M) = M + M^T``. The paper defines ``sym(M) = (M + M^T) / 2``; with
  that factor the LMIs are not the bounded-real lemma: ``sym`` in place of
  ``He`` is the same as halving ``A`` and ``Bu``. Its LMIs with ``gamma0``
  hold only where the closed loop has norm below ``gamma0 / 2``
  (H-infinity; ``gamma0 / sqrt(2)`` for H2): the stated bound is off by
  that factor and the smallest feasible ``gamma0`` is twice (sqrt(2) times)
  the Riccati optimum, which the He form reaches (checked against Riccati
  in ``tests/lmi/test_synthesis.py``).
- Theorem 2's per-actuator block uses ``row_i(W)`` (the paper writes ``W``).
- Theorem 1's Gramian bound is a constraint of its own when ``gamma0 > 1``:
  there Theorem 1's optimum can exceed the plain state-feedback H-infinity
  optimum (the Riccati one), which it equals when that optimum is below 1.

After the first solver failure the minimum-gamma0 problem is solved to tell
an infeasible specification (:class:`InfeasibleSpecificationError`) from a
numerical failure (:class:`SolverFailureError`).
"""

import time
from collections.abc import Mapping, Sequence
from typing import Any

from numpy.typing import ArrayLike
from pydrake.solvers import SolverOptions

from drake_sparse.common.errors import SolverFailureError
from drake_sparse.common.spec import FailureSpec
from drake_sparse.lmi.arguments import (
    check_common,
    check_failures,
    check_positive,
    check_reductions,
    check_weights,
)
from drake_sparse.lmi.cuts import WorkingSet
from drake_sparse.lmi.formulations import (
    make_builder,
    resolve_solver,
    solve_formulation,
)
from drake_sparse.lmi.gamma0 import (
    compare_with_minimum,
    margin_dominated,
    minimum_with_point,
    refuse_loose,
)
from drake_sparse.lmi.solution import LmiSolution, solution_from_attempt
from drake_sparse.lmi.solve import (
    ProgramCache,
    Reductions,
    solver_failure,
)
from drake_sparse.model.lpv import AffineLpvModel
from drake_sparse.model.parameter_factors import ParameterFactor
from drake_sparse.solvers.registry import (
    get_solver,
    merged_options,
)

__all__ = [
    "solve_sparse_lmi",
]

# CVXOPT's options for a bank's programs unless the caller sets them
# (solve_sparse_lmi, below).
_BANK_CVXOPT = {"refinement": 3}


def solve_sparse_lmi(
    model: AffineLpvModel, *, norm: str, gamma0: float, gamma_ub: float,
    weights: ArrayLike | None = None,
    actuators: Sequence[int] | None = None, scheduled: bool = True,
    solver: str = "auto",
    solver_options: Mapping[Any, Any] | SolverOptions | None = None,
    reductions: Reductions | None = None, formulation: str = "vertices",
    factors: Sequence[ParameterFactor] | None = None, retries: bool = True,
    failures: FailureSpec | None = None,
    working_set: WorkingSet | None = None,
    programs: ProgramCache | None = None,
) -> LmiSolution:
    """Solves Theorem 1 (H-infinity) or Theorem 2 (H2) for one weight vector.

    Minimises ``alpha^T Gamma`` subject to the LMIs of the theorem at every
    vertex of the model's box, ``0 <= gamma_i <= gamma_ub`` and
    ``||G_{w -> z}|| < gamma0``.

    Parameters
    ----------
    model : AffineLpvModel
        The plant, affine in ``rho`` over its box.
    norm : {"hinf", "h2"}
        The performance norm (Theorem 1 or 2). H2 needs ``Dw = 0``.
    gamma0 : float
        The performance bound (positive, finite).
    gamma_ub : float
        Upper bound on every ``gamma_i`` (positive; ``inf`` for no bound).
    weights : array_like, optional
        ``alpha``, positive and finite, one per actuator (length ``nu``) or
        one per selected actuator; default ones.
    actuators : sequence of int, optional
        The 0-based actuators that get variables (default: all). The others'
        rows of ``W`` are exactly zero.
    scheduled : bool, optional
        ``W(rho) = W0 + sum_j rho_j W_j`` (default) or a constant ``W``.
    solver : str, optional
        ``"auto"`` (default: the faster per formulation and norm, now
        ``"cvxopt"`` for all; see
        :data:`drake_sparse.solvers.registry.AUTO_SOLVERS`), ``"cvxopt"``,
        ``"clarabel"``, ``"clarabel-drake"``, ``"mosek"`` (when licensed),
        ``"scs"`` or ``"csdp"``.
    solver_options : dict or pydrake.solvers.SolverOptions, optional
        Options for the solver (dict keys: the solver's option names, or
        ``CommonSolverOption`` values), applied over the defaults here.
    reductions : Reductions, optional
        The exact reductions to apply (default: all; switching one off
        gives the same optimum with a larger program).
    formulation : {"vertices", "multiplier", "cuts", "auto"}, optional
        ``"vertices"`` (default): the LMIs at the ``2**p`` vertices, exact
        for a full ``W_j`` per parameter. ``"cuts"``: the same LMIs at a
        working set of vertices, grown by an oracle over all vertices
        until none is violated (:mod:`drake_sparse.lmi.cuts`).
        ``"multiplier"``: one LMI per
        condition over the box with multipliers, size linear in ``p``,
        ``W_j = V_j R_xj^T`` of the parameter's rank; sufficient only (its
        optimum is never below the vertex form's). ``"auto"``: vertices up
        to ``AUTO_MAX_VERTEX_PARAMS`` parameters, multipliers beyond (see
        :mod:`drake_sparse.lmi.formulations`).
    factors : list of ParameterFactor, optional
        The multiplier form's factors ``[[A_j, Bw_j], [Cz_j, Dw_j]] =
        L_j R_j^T`` (default: :func:`parameter_factors`).
    failures : FailureSpec, optional
        Tolerate the failure of up to ``failures.k`` of the selected
        actuators with ``failures.gamma0_failed`` (passive: one controller;
        reconfigure: a bank, ``LmiSolution.scenarios``); vertex formulation
        only (:mod:`drake_sparse.lmi.failures`). None: no failures.
    retries : bool, optional
        After a numerical failure, try again in other state coordinates
        and with a larger margin (default). ``False``: one attempt, for a
        caller with a cheaper fallback (the polish and the reweighting's
        removals fall back to :func:`minimum_gamma0_design`; near the
        smallest gamma0 the l1 problem is thin and its retries fail too,
        at 4 solves each: the study's H-infinity LPV design at
        sqrt(gamma_UB) = 14). Infeasibility is still diagnosed.
    working_set : WorkingSet, optional
        ``formulation="cuts"``: the vertices to start from, updated in
        place (default: the one shared by this model's cuts solves,
        :func:`drake_sparse.lmi.cuts.shared_working_set`).
    programs : ProgramCache, optional
        Programs kept across calls that differ only in ``weights`` (the
        reweighting's solves): the vertex and multiplier forms solve the
        kept program with the new weights instead of building it again
        (the same answer). Default: built for this call.

    Returns
    -------
    LmiSolution

    Raises
    ------
    InfeasibleSpecificationError
        When ``gamma0`` is below the smallest achievable value for this
        ``gamma_ub`` (the message and ``feasible_gamma0`` give it), or
        ``gamma_ub`` admits no design at all.
    SolverFailureError
        When the solver fails numerically or returns a point that violates
        the LMIs, after retries with problem scaling.
    SolverUnavailableError
        When ``solver`` is unknown, not installed or not licensed.
    ProgramTooLargeError
        (a ValueError) When the program's estimated memory exceeds
        :func:`~drake_sparse.lmi.formulations.program_memory_limit`; raised
        before it is built.
    ValueError
        For invalid arguments (naming the argument), and for
        ``formulation="vertices"`` with more than
        ``MAX_VERTEX_PARAMETERS`` parameters.

    Examples
    --------
    >>> import numpy as np
    >>> from drake_sparse.model.lpv import AffineLpvModel
    >>> m = AffineLpvModel(A=np.zeros((1, 1)), Bu=np.ones((1, 1)),
    ...     Bw=np.ones((1, 1)), Cz=np.array([[1.0], [0.0]]),
    ...     Du=np.array([[0.0], [1.0]]), Dw=np.zeros((2, 1)))
    >>> sol = solve_sparse_lmi(m, norm="h2", gamma0=2.0, gamma_ub=10.0)
    >>> bool(sol.gain()[0, 0] < 0)
    True
    """
    t_start = time.perf_counter()
    selected, pw = check_common(model, norm, actuators, scheduled)
    gamma0 = check_positive("gamma0", gamma0)
    gamma_ub = check_positive("gamma_ub", gamma_ub, allow_inf=True)
    alpha = check_weights(weights, model.nu, selected, actuators)
    reductions = check_reductions(reductions)
    failures = check_failures(failures, gamma0)
    name = get_solver(resolve_solver(solver, model, formulation, norm)).name
    if (failures is not None and failures.mode == "reconfigure"
            and name == "cvxopt" and (solver_options is None or (
                isinstance(solver_options, Mapping)
                and "refinement" not in solver_options))):
        # The bank's l1 programs (one controller per scenario sharing the
        # gamma_i) stop on a numerical error with one step of iterative
        # refinement of the KKT solves, where three converge (the 3-bar
        # LPV wing at every gamma_ub up to 1000, docs/failures.md).
        solver_options = {**_BANK_CVXOPT, **(solver_options or {})}
    opts = merged_options(name, solver_options)
    build = make_builder(
        model, formulation=formulation, factors=factors, norm=norm,
        gamma0=gamma0, gamma_ub=gamma_ub, alpha=alpha, selected=selected,
        pw=pw, minimise_gamma0=False, reductions=reductions,
        failures=failures,
        working_set=working_set)
    spec: dict[str, Any] = dict(norm=norm, gamma0=gamma0, gamma_ub=gamma_ub,
                actuators=selected, scheduled=scheduled, solver=name,
                reductions=reductions, formulation=formulation,
                factors=build.factors, failures=failures)

    diagnosed: list[bool] = []
    # The diagnosis's minimum gamma0 and point: a failure carries them, so
    # a caller's fallback (the reweighting's removal check, the final
    # re-solve's minimum-gamma0 point) does not solve that problem again.
    found: dict[str, Any] = {}

    def diagnose() -> None:
        # Only an infeasible specification is reported from here; when the
        # minimum-gamma0 solve itself fails, the retries go on.
        diagnosed.append(True)
        try:
            if failures is None:
                found["g"], found["point"] = minimum_with_point(
                    model, working_set=working_set,
                    **{k: v for k, v in spec.items() if k != "failures"})
            else:
                compare_with_minimum(model, **spec)
        except SolverFailureError:
            pass

    att = solve_formulation(build, name, opts,
                             on_failure=diagnose, retries=bool(retries),
                             programs=programs)
    if att.v is None and att.outcome.infeasible:
        g_min = compare_with_minimum(model, **spec)
        refuse_loose(model, spec, alpha, att)
        raise SolverFailureError(
            f"solver {name!r} reported {att.status!r} for gamma0 = "
            f"{gamma0:g}, gamma_ub = {gamma_ub:g}, although the "
            f"minimum-gamma0 problem gives gamma0 = {g_min:.6g} as "
            "achievable: a numerical failure",
            status=att.status,
        )
    if not att.ok:
        if not diagnosed:
            diagnose()
        refuse_loose(model, spec, alpha, att)
        err = solver_failure(name, att, f"{norm} synthesis with gamma0 = "
                                  f"{gamma0:g}, gamma_ub = {gamma_ub:g}")
        err.minimum_gamma0 = found.get("g")
        err.minimum_point = found.get("point")
        raise err
    if margin_dominated(att):
        refuse_loose(model, spec, alpha, att)
    return solution_from_attempt(
        att, build, model=model, alpha=alpha, norm=norm, gamma0=gamma0,
        gamma_ub=gamma_ub,
        selected=selected, scheduled=scheduled, name=name, t_start=t_start,
        status=att.status)
