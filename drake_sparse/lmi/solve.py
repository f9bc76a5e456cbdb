"""Posing, solving and checking one LMI program.

A formulation (:mod:`drake_sparse.lmi.vertex` or
:mod:`drake_sparse.lmi.multiplier`) builds an :class:`LmiProblem`: a list of
LMIs ``M(v) <= -delta I`` affine in one decision vector ``v``, linear
inequalities and a linear cost. This module turns it into a Drake
MathematicalProgram (:meth:`LmiProblem.to_program`), solves it once
(:func:`solve_once`, the single place where a solver is called), re-checks
every LMI of the formulation, imposed or implied, with numpy at the returned
point (:meth:`LmiProblem.violations`) and retries in other state
coordinates (:func:`solve_with_retries`).

Strict inequalities are imposed with a margin: every LMI ``M < 0`` is posed
as ``M <= -delta I`` and every linear inequality ``a v < b`` as
``a v <= b - delta``, with ``delta = eps * max(1, S)``, ``S`` the largest
``|entry|`` of all the LMIs' constant and coefficient matrices and ``eps`` =
1e-7
(1e-5 for SCS): solvers meet their tolerances relative to the problem's data,
so the margin is relative to it too (on the wing, ``delta`` is 1.3e-5 and
moves the optimum by 0.06%). After every solve each LMI, those left out
because they are implied included, is evaluated with numpy at the returned
point; unless its largest eigenvalue is below ``-1e-12 max(1, max |M|)``
(strictly negative beyond rounding), the point counts as a failure, whatever
status the solver reported. A failure is retried in the coordinates
``x = t x~`` (``t`` = 0.3, then 3: a congruence, so the same problem, better
or worse conditioned), and, when the solver converged but its point missed,
once with a 100x margin; then :class:`SolverFailureError` carries the
solver's status. The solvers themselves (names, margins, options, the
solve) are the backends of :mod:`drake_sparse.solvers.registry`; their
answer is a :class:`drake_sparse.solvers.contract.SolverResult`, whose
``outcome`` this module acts on.

Solves that differ only in their linear cost (the reweighting's weights,
:mod:`drake_sparse.sparsity.reweighting`) share one program: a
:class:`ProgramCache` keeps the :class:`BuiltProgram` of a problem (the
LmiProblem, its MathematicalProgram and the solver's prepared program,
:meth:`drake_sparse.solvers.contract.SdpSolver.prepare`) under a key that
names everything the build depends on but the cost
(:class:`CostOnly`), and :func:`solve_with_retries` given both solves the
kept program with the new cost instead of building it again. The answer is
the one a fresh build gives (the solver sees the same data).
"""

from collections import OrderedDict
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from pydrake.solvers import MathematicalProgram, SolutionResult, SolverOptions

from drake_sparse.common.errors import InvalidArgumentError, SolverFailureError
from drake_sparse.lmi.algebra import Affine, LayoutOps
from drake_sparse.model.lpv import AffineLpvModel
from drake_sparse.solvers.contract import Outcome, PreparedProgram
from drake_sparse.solvers.registry import get_solver

# Strictness of the numpy check, relative to the LMI's size at the point.
STRICT = 1e-12


@dataclass(frozen=True)
class Reductions:
    """The exact reductions applied by the formulations (all on by default).

    Each one is proved next to its code in :mod:`drake_sparse.lmi.vertex`;
    they are switched off one by one in ``benchmarks/bench_synthesis.py
    --ablation`` to measure what each buys.

    Attributes
    ----------
    eliminate_w : bool
        Schur-eliminate Theorem 1's constant ``-gamma0 I`` block of ``w``.
    drop_implied : bool
        Leave out the Gramian bound when ``gamma0 <= 1`` and ``X > 0``
        (implied by the other LMIs; still checked).
    gram : bool
        The Gram form of the scheduled per-actuator blocks (vertex form).
    h2_congruence : bool
        The congruence that splits Theorem 2's output LMI (vertex form).
    """

    eliminate_w: bool = True
    drop_implied: bool = True
    gram: bool = True
    h2_congruence: bool = True


@dataclass
class Lmi:
    """One LMI ``M(v) <= -delta I`` (imposed) or only checked (implied)."""

    name: str
    M: Affine
    delta: float
    imposed: bool = True


@dataclass
class LmiProblem:
    """One LMI program, as a formulation built it.

    Attributes
    ----------
    layout : object
        The decision vector's layout (``n`` entries; ``sgam`` the slice of
        the per-actuator bounds; ``unpack(v)`` gives ``(X, W, gammas, Z)``).
    lmis : list
        The LMIs ``M(v) <= -delta I``; each has ``name``, ``M`` (affine in
        ``v``), ``delta`` and ``imposed`` (False: implied, only checked).
    linear : list of tuple
        ``(name, a, b, delta)``: ``a @ v <= b - delta``.
    cost : numpy.ndarray
        The linear cost on ``v``.
    gamma_ub : float
        The upper bound on every ``gamma_i``.
    formulation : str
        ``"vertices"`` or ``"multiplier"``.
    """

    # The vertex form's Layout or the multiplier form's MultiplierLayout.
    layout: LayoutOps
    lmis: list[Lmi]
    # (name, a, b, delta): a . v <= b - delta
    linear: list[tuple[str, np.ndarray, float, float]]
    cost: np.ndarray  # linear cost on v
    gamma_ub: float
    formulation: str = "vertices"
    extra: dict[str, Any] = field(default_factory=dict)

    def to_program(self) -> tuple[MathematicalProgram, np.ndarray, int]:
        """``(prog, v, count)``: the MathematicalProgram, its decision
        vector and the number of LMI constraints in it."""
        return _to_program(self)

    def violations(self, v: np.ndarray) -> list[str]:
        """Descriptions of the LMIs and inequalities violated at ``v``."""
        return _violations(self, v)


def in_coordinates(model: AffineLpvModel, t: float) -> AffineLpvModel:
    """The model in the coordinates ``x = t x~`` (a scalar state scaling).

    Every LMI of the new model is congruent to the old one (``X = t^2 X~``,
    ``W = t W~``, ``Z`` and ``Gamma`` unchanged), so the problem is the same;
    only its numerical conditioning changes.
    """
    if t == 1.0:
        return model
    return AffineLpvModel(
        A=list(model.A),
        Bu=list(model.Bu / t),
        Bw=list(model.Bw / t),
        Cz=list(model.Cz * t),
        Du=list(model.Du),
        Dw=list(model.Dw),
        rho_lower=model.rho_lower,
        rho_upper=model.rho_upper,
        parameter_names=model.parameter_names,
        exogenous=model.exogenous,
        rate_bounds=model.rate_bounds,
    )


def set_margins(
    lmis: Sequence[Lmi], linear: Sequence[tuple[str, np.ndarray, float]],
    eps: float,
) -> list[tuple[str, np.ndarray, float, float]]:
    """One margin ``delta = eps * max(1, S)`` for every imposed LMI and
    linear inequality, ``S`` the largest ``|entry|`` of the LMIs' data.

    Solvers meet their tolerances relative to the whole problem's data and
    solution, so a margin relative to one LMI's data can be below the
    solver's error (measured on the wing's per-actuator Gram LMIs, whose
    data is O(1) but whose G is O(gamma)). The price: an LMI with a -X
    block forces X >= delta I, which is felt when X is small. Returns the
    linear inequalities with their margin, ``(name, a, b, delta)``.
    """
    delta = eps * max(1.0, _data_scale(lmis))
    for lmi in lmis:
        lmi.delta = delta if lmi.imposed else 0.0
    return [(name, a, b, delta) for name, a, b in linear]


def _data_scale(lmis):
    """The largest ``|entry|`` of the constant and coefficient matrices."""
    return max(
        max(float(np.max(np.abs(lmi.M.const), initial=0.0)),
            float(np.max(np.abs(lmi.M.coef), initial=0.0)))
        for lmi in lmis
    )


def _to_program(problem):
    """The MathematicalProgram of `problem`: compact LMIs on one vector."""
    lay = problem.layout
    prog = MathematicalProgram()
    v = prog.NewContinuousVariables(lay.n, "v")
    count = 0
    for lmi in problem.lmis:
        if not lmi.imposed:
            continue
        coef = lmi.M.coef
        used = np.flatnonzero(np.any(coef != 0, axis=(1, 2)))
        m = lmi.M.const.shape[0]
        # Drake's LMI is F0 + sum_k x_k F_k >= 0; ours is M <= -delta I.
        F = [-lmi.M.const - lmi.delta * np.eye(m)]
        F.extend(-coef[used])
        prog.AddLinearMatrixInequalityConstraint(F, v[used])
        count += 1
    if lay.ns:
        # gamma_i >= 0 is implied by the per-actuator blocks; the upper
        # bound is the hardware limit gamma_UB.
        prog.AddBoundingBoxConstraint(0.0, problem.gamma_ub, v[lay.sgam])
    if problem.linear:
        A = np.array([a for _, a, _, _ in problem.linear])
        b = np.array([b - d for _, _, b, d in problem.linear])
        used = np.flatnonzero(np.any(A != 0, axis=0))
        prog.AddLinearConstraint(A[:, used], np.full(b.size, -np.inf), b,
                                 v[used])
    used = np.flatnonzero(problem.cost)
    if used.size:
        prog.AddLinearCost(problem.cost[used], 0.0, v[used])
    return prog, v, count


def _violations(problem, v):
    """The LMIs (imposed or implied) not satisfied at `v` (numpy check).

    An LMI counts as violated unless its largest eigenvalue is below
    ``-1e-12 max(1, max |M(v)|)``: strictly negative, by more than rounding
    (the theorems need < 0). The margin imposed in the program is there to
    make this hold although the solver meets the LMIs only to its
    tolerance. Linear inequalities likewise.
    """
    bad = []
    for lmi in problem.lmis:
        M = lmi.M.const + np.tensordot(v, lmi.M.coef, axes=1)
        M = 0.5 * (M + M.T)
        lam = float(np.max(np.linalg.eigvalsh(M)))
        tol = STRICT * max(1.0, float(np.max(np.abs(M))))
        if not lam < -tol:
            bad.append(f"{lmi.name}: max eigenvalue {lam:.3g} (must be "
                       f"< 0; imposed <= {-lmi.delta:.3g})")
    return bad + bound_violations(problem, v)


def bound_violations(problem: LmiProblem, v: np.ndarray) -> list[str]:
    """The bounds ``gamma_i <= gamma_ub`` and the linear inequalities of
    ``problem`` not satisfied at ``v`` (the part of
    :meth:`LmiProblem.violations` that does not depend on how the LMIs are
    held; the vertex generation's problem checks its LMIs itself).
    """
    bad = []
    lay = problem.layout
    gam = v[lay.sgam]
    if gam.size and not np.max(gam) <= problem.gamma_ub * (1 + 1e-7):
        bad.append(f"gamma_i <= gamma_ub = {problem.gamma_ub:g}: max gamma_i "
                   f"= {np.max(gam):.9g}")
    for name, a, b, d in problem.linear:
        val = float(a @ v)
        if not val < b - STRICT * max(1.0, abs(b)):
            bad.append(f"{name}: {val:.9g} not below {b:.9g} (imposed "
                       f"<= {b - d:.9g})")
    return bad


@dataclass
class Attempt:
    """One solve of one LmiProblem (see :func:`solve_once`)."""

    problem: LmiProblem
    v: np.ndarray | None  # the solution in the scaled coordinates
    status: str  # the backend's words (with retries' notes appended)
    outcome: Outcome
    result: SolutionResult
    solver_time: float
    iterations: int | None
    num_variables: int
    num_lmis: int
    violations: list[str]
    scaling: float

    @property
    def ok(self) -> bool:
        """A found point at which every LMI holds (the numpy check)."""
        return (self.v is not None and not self.violations
                and self.outcome.found)

    def unpack(self) -> tuple[Any, Any, Any, Any]:
        """(X, W, gammas, Z) in the model's own coordinates."""
        # Each formulation's layout unpacks its own decision vector.
        layout: Any = self.problem.layout
        X, W, gammas, Z = layout.unpack(self.v)
        t = self.scaling
        return t * t * X, t * W, gammas, Z


def solve_once(problem: LmiProblem, name: str, options: SolverOptions, *,
               scaling: float = 1.0,
               built: "BuiltProgram | None" = None) -> Attempt:
    """Solves one built problem with one solver: the single solve step.

    Parameters
    ----------
    problem : LmiProblem
        The problem (in the coordinates ``x = scaling x~``).
    name : str
        A validated solver name (a key of
        :data:`drake_sparse.solvers.registry.SOLVERS`).
    options : pydrake.solvers.SolverOptions
        The solver's options (see
        :func:`drake_sparse.solvers.registry.merged_options`).
    scaling : float, optional
        The state scaling the problem was built in (recorded only).
    built : BuiltProgram, optional
        The program of a problem that differs from ``problem`` in its
        cost only: solved with ``problem.cost`` instead of building
        ``problem``'s program.

    Returns
    -------
    Attempt
        With the numpy check of every LMI of the problem at the returned
        point in ``violations`` (empty: all hold); ``v`` is None for an
        infeasibility verdict or non-finite values.
    """
    if built is None:
        prog, v, count = problem.to_program()
        r = get_solver(name).solve(prog, v, options)
    else:
        prog, count = built.prog, built.count
        r = built.prepared(name).solve(problem.cost, options)
    x, infeasible = r.x, r.outcome.infeasible
    if infeasible or x is None:
        x, viol = None, [] if infeasible else [r.status]
    elif np.all(np.isfinite(x)):
        viol = problem.violations(x)
    else:
        x, viol = None, ["the solver returned non-finite values"]
    return Attempt(problem, x, r.status, r.outcome, r.solution_result,
                    r.solve_time, r.iterations, prog.num_vars(), count,
                    viol, scaling)



@dataclass
class BuiltProgram:
    """One LmiProblem's MathematicalProgram, kept for solves that change
    only its cost (:func:`solve_once`'s ``built``).

    Attributes
    ----------
    problem : LmiProblem
        The problem it was built from (with that build's cost).
    prog : pydrake.solvers.MathematicalProgram
    v : numpy.ndarray of pydrake.symbolic.Variable
        Its decision vector (the problem's ``v``).
    count : int
        The number of LMI constraints in it.
    solvers : dict
        The solvers' prepared programs, by solver name
        (:meth:`~drake_sparse.solvers.contract.SdpSolver.prepare`, made at
        the first solve with that solver).
    """

    problem: LmiProblem
    prog: MathematicalProgram
    v: np.ndarray
    count: int
    solvers: dict[str, PreparedProgram] = field(default_factory=dict)

    @classmethod
    def build(cls, problem: LmiProblem) -> "BuiltProgram":
        """The program of ``problem`` (:meth:`LmiProblem.to_program`).

        Parameters
        ----------
        problem : LmiProblem

        Returns
        -------
        BuiltProgram
        """
        prog, v, count = problem.to_program()
        return cls(problem, prog, v, count)

    def prepared(self, name: str) -> PreparedProgram:
        """The program prepared for solver ``name`` (made once).

        Parameters
        ----------
        name : str
            A validated solver name.

        Returns
        -------
        PreparedProgram
        """
        if name not in self.solvers:
            self.solvers[name] = get_solver(name).prepare(self.prog, self.v)
        return self.solvers[name]


@dataclass(frozen=True)
class CostOnly:
    """How the problems of one builder differ from those of another that
    only weights differently: the key of their program and their cost.

    A formulation's builder (:func:`drake_sparse.lmi.formulations.
    make_builder`) carries one when its problems for the same ``(t,
    eps)`` differ, across weights, in their linear cost alone.

    Attributes
    ----------
    key : hashable
        Everything the build depends on but the cost (with the model's
        ``id``; ``keep`` holds the model so that the id stays its own).
    cost : callable
        ``cost(problem)``: this builder's cost vector for a problem of
        the same key (built with other weights).
    keep : object
        Kept alive with the program (the model).
    """

    key: Hashable
    cost: Callable[[LmiProblem], np.ndarray]
    keep: object = None


class ProgramCache:
    """Built programs kept across solves that differ only in their cost.

    Holds at most ``size`` programs (the most recent; at N = 16 one is
    several hundred MB); a program not held is built, after the oldest is
    dropped when the cache is full.

    Parameters
    ----------
    size : int, optional
        The number of programs kept (default 1: the reweighting's solves
        on one actuator set follow one another).

    Attributes
    ----------
    hits, misses : int
        Solves that found their program, and builds.

    Examples
    --------
    >>> cache = ProgramCache()
    >>> cache.hits, cache.misses, len(cache)
    (0, 0, 0)
    """

    def __init__(self, size: int = 1) -> None:
        if isinstance(size, bool) or not isinstance(size, int) or size < 1:
            raise InvalidArgumentError(
                f"size must be an integer >= 1, got {size!r}")
        self.size = size
        self.hits = 0
        self.misses = 0
        self._programs: OrderedDict[Hashable, tuple[object, BuiltProgram]] = (
            OrderedDict())

    def __len__(self) -> int:
        return len(self._programs)

    def program(self, key: Hashable, build: Callable[[], LmiProblem],
                keep: object = None) -> BuiltProgram:
        """The program kept under ``key``, else ``build()``'s (kept).

        Parameters
        ----------
        key : hashable
        build : callable
            Of no arguments: the LmiProblem to build the program of.
        keep : object, optional
            Kept alive with it (see :class:`CostOnly`).

        Returns
        -------
        BuiltProgram
        """
        if key in self._programs:
            self.hits += 1
            self._programs.move_to_end(key)
            return self._programs[key][1]
        self.misses += 1
        while len(self._programs) >= self.size:
            # (Before the build: two large programs are never held.)
            self._programs.popitem(last=False)
        built = BuiltProgram.build(build())
        self._programs[key] = (keep, built)
        return built

    def clear(self) -> None:
        """Drops every program."""
        self._programs.clear()


def _attempt(build, t, eps, name, options, programs, reuse):
    """One attempt of :func:`solve_with_retries`: the kept program with
    this builder's cost when ``programs`` and ``reuse`` allow, else a
    fresh build."""
    if programs is None or reuse is None:
        return solve_once(build(t, eps), name, options, scaling=t)
    built = programs.program((reuse.key, t, eps), lambda: build(t, eps),
                             keep=reuse.keep)
    problem = replace(built.problem, cost=reuse.cost(built.problem))
    return solve_once(problem, name, options, scaling=t, built=built)


# Retries on numerical failure: state scalings x = t x~ tried in turn
# (first-attempt failures on the wing were cured by t = 0.3), and a larger
# LMI margin when the solver's point misses the margin.
STATE_SCALINGS = (1.0, 0.3, 3.0)
_MARGIN_GROWTH = 100.0


def solve_with_retries(build: Callable[[float, float], LmiProblem],
                       name: str, options: SolverOptions,
                       on_failure: Callable[[], object] | None = None,
                       retries: bool = True,
                       programs: ProgramCache | None = None,
                       reuse: CostOnly | None = None) -> Attempt:
    """Solves with retries; returns the first good Attempt, else the last.

    With ``programs`` and ``reuse`` (the builder's :class:`CostOnly`),
    each attempt solves the program kept in ``programs`` for its ``(t,
    eps)`` with this builder's cost, building it only when none is kept
    (the same answer as a fresh build).

    With ``retries=False`` one attempt only (no other state scaling, no
    larger margin): for callers with a cheaper fallback of their own.

    ``build(t, eps)`` returns the LmiProblem in the coordinates ``x = t x~``
    with the margin ``eps``. An infeasibility verdict is returned at once
    (scaling does not change it; the caller finds out which bound fails),
    unless it is Clarabel's ``AlmostPrimalInfeasible`` (an infeasibility
    certificate met only to the reduced tolerances): that one gets a second
    opinion, ``on_failure`` and then the next state scaling, and the
    returned attempt's status says which opinion decided.
    ``on_failure`` is called once, after the first failed attempt, and may
    raise (an infeasible specification often ends in a numerical failure
    rather than a certificate of infeasibility); not after a converged point
    that only misses the margin.
    """
    eps = get_solver(name).lmi_margin
    last = None
    spent = 0.0  # solver time of all attempts
    queue = [(t, 1.0) for t in (STATE_SCALINGS if retries
                                else STATE_SCALINGS[:1])]
    grown = not retries
    doubt = None  # an AlmostPrimalInfeasible verdict awaiting a second one
    while queue:
        t, growth = queue.pop(0)
        att = _attempt(build, t, eps * growth, name, options, programs,
                       reuse)
        spent += att.solver_time
        att.solver_time = spent
        if doubt is not None:
            att.status += f" (second opinion at t = {t:g} after {doubt})"
        if att.outcome.infeasible:
            if att.outcome is not Outcome.ALMOST_INFEASIBLE or (
                    doubt is not None):
                return att
            # Only almost infeasible: ask again (the minimum-gamma0 problem
            # via on_failure, then other coordinates).
            doubt = f"{att.status} at t = {t:g}"
            queue = [q for q in queue if q[0] != t]
            if on_failure is not None:
                on_failure()
                on_failure = None
            last = att
            continue
        last = att
        if att.ok:
            return att
        converged = att.outcome.found
        if on_failure is not None and not converged:
            # (A converged point that misses the margin is no sign of an
            # infeasible specification.)
            on_failure()
            on_failure = None
        if converged and att.v is not None and not grown:
            # The solver converged but not to within the margin: a larger
            # margin, same coordinates, once.
            grown = True
            queue.insert(0, (t, _MARGIN_GROWTH))
    assert last is not None  # (the queue starts with one attempt or more)
    return last


def solver_failure(name: str, attempt: Attempt,
                   what: str) -> SolverFailureError:
    detail = "; ".join(attempt.violations[:3]) if attempt.violations else ""
    msg = (
        f"{what}: solver {name!r} failed, also after retries with the state "
        f"scalings x = t x~, t in {list(STATE_SCALINGS)}, and a "
        f"{_MARGIN_GROWTH:g}x larger LMI margin; last status "
        f"{attempt.status!r} ({attempt.result.name})"
    )
    if detail:
        msg += f"; the returned point violates: {detail}"
    return SolverFailureError(msg, status=attempt.status)
