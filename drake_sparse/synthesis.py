"""Theorems 1 and 2 as LMIs in Drake's MathematicalProgram.

This is the "LMI synthesis" stage of the pipeline. For an
:class:`~drake_sparse.lpv.AffineLpvModel` over its parameter box it finds a
state feedback ``u = K(rho) x`` with ``K(rho) = W(rho) X^-1`` that meets a
closed-loop H-infinity (Theorem 1) or H2 (Theorem 2) bound ``gamma0`` from
``w`` to ``z`` while minimising the weighted l1 norm ``alpha^T Gamma`` of the
per-actuator bounds ``||G_{w -> u_i}||_H2 < sqrt(gamma_i)``.

Decision variables: a common symmetric ``X > 0`` (one quadratic Lyapunov
function for the whole box), ``W(rho) = W0 + sum_j rho_j W_j`` (scheduled) or
a constant ``W`` (robust), ``gamma_i`` for the selected actuators only, for
H2 a symmetric ``Z`` (``nz x nz``), and for a scheduled ``W`` one small
symmetric ``G_a`` per selected actuator (below). Rows of ``W`` for
unselected actuators are exactly zero and are not variables.

Conventions and corrections to the paper:

- ``He(M) = M + M^T``. The paper defines ``sym(M) = (M + M^T) / 2``; with
  that factor the LMIs are not the bounded-real lemma: ``sym`` in place of
  ``He`` is the same as halving ``A`` and ``Bu``. Its LMIs with ``gamma0``
  hold only where the closed loop has norm below ``gamma0 / 2``
  (H-infinity; ``gamma0 / sqrt(2)`` for H2): the stated bound is off by
  that factor and the smallest feasible ``gamma0`` is twice (sqrt(2) times)
  the Riccati optimum, which the He form reaches (checked against Riccati
  in ``tests/test_synthesis.py``).
- Theorem 2's per-actuator block uses ``row_i(W)`` (the paper writes ``W``).
- Every LMI is affine in ``rho`` (``X`` is constant), so it is imposed at the
  ``2**p`` vertices of the box. A scheduled ``W(rho)`` therefore needs
  ``Bu`` and ``Du`` independent of ``rho`` (else ``Bu(rho) W(rho)`` is
  quadratic in ``rho``).

Strict inequalities are imposed with a margin: every LMI ``M < 0`` is posed
as ``M <= -delta I`` and every linear inequality ``a v < b`` as
``a v <= b - delta``, with ``delta = eps * max(1, S)``, ``S`` the largest
|entry| of all the LMIs' constant and coefficient matrices and ``eps`` = 1e-7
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
solver's status. After the first solver failure the minimum-gamma0 problem
is solved to tell an infeasible specification
(:class:`InfeasibleSpecificationError`) from a numerical failure.

The LMIs are added with ``AddLinearMatrixInequalityConstraint`` and constant
coefficient matrices assembled here (no slack matrices). Exact reductions,
each proved next to its code:

- H-infinity: the constant ``-gamma0 I`` block of ``w`` is eliminated by a
  Schur complement (when ``Bw`` and ``Dw`` do not depend on ``rho``).
- H-infinity with ``gamma0 <= 1``: the Gramian bound is implied by the
  (1, 1) block of the eliminated bounded-real LMI and is only checked.
- ``X > 0`` is implied by the ``-X`` blocks of the other LMIs.
- Blocks that do not depend on ``rho`` are imposed once, not per vertex.
- Scheduled ``W``: the ``2**p`` per-actuator blocks of actuator ``a`` become
  one LMI ``[[-G_a, What_a], [*, -X]] < 0`` with ``What_a = [w_a0; ...;
  w_ap]`` (row ``a`` of ``W_0..W_p``) and ``2**p`` linear inequalities
  ``r^T G_a r < gamma_a``, ``r = [1; rho]``. This adds the symmetric
  ``G_a`` (``(1+p) x (1+p)``) to the variables but removes 160 of the 192
  cones of the paper's wing problem.
- H2: with ``z0 = C0 x`` the rows of ``z`` without ``u`` and ``F1`` the
  others, the congruence ``z0 <- z0 + C0 x`` turns Theorem 2's output LMI
  into one with a zero ``(z0, x)`` block, which splits into two cliques
  (on the wing with ``u`` in ``z``: 553 s to 126 s).

Clarabel runs with ``chordal_decomposition_compact = 0``: its default
(compact) chordal decomposition of the bounded-real LMIs ends in
``NumericalError`` on the wing (from two vertices on); the standard
decomposition converges. Drake 1.51 accepts but ignores
``chordal_decomposition_enable`` and has no ``direct_solve_method`` option:
its Clarabel always factors with qdldl, about twice as slow on these SDPs as
the supernodal faer that CVXPY's Clarabel uses (see
``benchmarks/bench_synthesis.py``).

Theorem 1's Gramian bound is a constraint of its own when ``gamma0 > 1``:
there Theorem 1's optimum can exceed the plain state-feedback H-infinity
optimum (the Riccati one), which it equals when that optimum is below 1.
"""

import math
import time
from dataclasses import dataclass

import numpy as np
from pydrake.solvers import (
    ClarabelSolver,
    CommonSolverOption,
    CsdpSolver,
    MathematicalProgram,
    MosekSolver,
    ScsSolver,
    SolutionResult,
    SolverOptions,
)

from drake_sparse.lpv import AffineLpvModel

__all__ = [
    "InfeasibleSpecificationError",
    "LmiSolution",
    "SolverFailureError",
    "SolverUnavailableError",
    "available_solvers",
    "minimum_gamma0",
    "solve_sparse_lmi",
]

_NORMS = ("hinf", "h2")

# Drake solver names accepted by `solver=`, in order of preference.
_SOLVERS = {
    "clarabel": ClarabelSolver,
    "mosek": MosekSolver,
    "scs": ScsSolver,
    "csdp": CsdpSolver,
}

# Relative LMI margin (strictness): M <= -delta I with delta = eps *
# max(1, largest |entry| of the problem's LMI data). Solvers meet their
# tolerances relative to the data, so the margin is relative too;
# first-order SCS is less accurate than the interior-point solvers.
_EPS = {"clarabel": 1e-7, "mosek": 1e-7, "csdp": 1e-7, "scs": 1e-5}

# Strictness of the numpy check, relative to the LMI's size at the point.
_STRICT = 1e-12

# The exact reductions applied by _build (all on; switched off one by one in
# benchmarks/bench_synthesis.py --ablation to measure what each buys):
# eliminate_w: Schur-eliminate Theorem 1's constant -gamma0 I block of w;
# drop_implied: leave out the Gramian bound when gamma0 <= 1 and X > 0;
# gram: the Gram form of the scheduled per-actuator blocks.
# h2_congruence: the congruence that splits Theorem 2's output LMI.
_REDUCTIONS = {"eliminate_w": True, "drop_implied": True, "gram": True,
               "h2_congruence": True}

# Statuses that mean "the specification is infeasible" (Drake's results).
_INFEASIBLE = (
    SolutionResult.kInfeasibleConstraints,
    SolutionResult.kInfeasibleOrUnbounded,
)


class InfeasibleSpecificationError(ValueError):
    """A bound of the specification cannot be met.

    Attributes
    ----------
    bound : str
        ``"gamma0"`` (the performance bound is below what any design with
        ``gamma_i <= gamma_ub`` achieves) or ``"gamma_ub"`` (no design with
        ``gamma_i <= gamma_ub`` meets the constraints for any ``gamma0``).
    requested : float
        The requested value of that bound.
    feasible_gamma0 : float or None
        The smallest achievable ``gamma0`` for the given ``gamma_ub`` (an
        infimum: ask for a little more), or None when ``bound`` is
        ``"gamma_ub"``.
    """

    def __init__(self, message, *, bound, requested, feasible_gamma0=None):
        super().__init__(message)
        self.bound = bound
        self.requested = float(requested)
        self.feasible_gamma0 = (
            None if feasible_gamma0 is None else float(feasible_gamma0)
        )


class SolverFailureError(RuntimeError):
    """The solver failed numerically (after retries with problem scaling).

    Attributes
    ----------
    status : str
        The solver's own status of the last attempt (for example Clarabel's
        ``"InsufficientProgress"``), or a description of the violated LMI
        when the solver reported success at a point that does not satisfy
        the LMIs.
    """

    def __init__(self, message, *, status):
        super().__init__(message)
        self.status = str(status)


class SolverUnavailableError(ValueError):
    """The requested solver is unknown, not installed or not licensed.

    Attributes
    ----------
    available : list of str
        The solver names that can be used here.
    """

    def __init__(self, message, *, available):
        super().__init__(message)
        self.available = list(available)


@dataclass
class LmiSolution:
    """The solution of one LMI synthesis problem (Theorem 1 or 2).

    Attributes
    ----------
    X : numpy.ndarray, shape (nx, nx)
        The common Lyapunov matrix (symmetric positive definite).
    W : numpy.ndarray, shape (1 + p, nu, nx)
        ``W(rho) = W[0] + sum_j rho_j W[1 + j]``; ``p = 0`` for a robust
        (``scheduled=False``) or LTI design. Rows of unselected actuators are
        exactly zero.
    gammas : numpy.ndarray, shape (nu,)
        Per-actuator bounds: ``||G_{w -> u_i}||_H2 < sqrt(gammas[i])`` over
        the box; 0 for unselected actuators.
    Z : numpy.ndarray or None
        The H2 output matrix ``Z`` (``nz x nz``), or None for H-infinity.
    objective : float
        ``alpha^T Gamma`` with the weights as given.
    norm : str
        ``"hinf"`` or ``"h2"``.
    gamma0 : float
        The performance bound imposed.
    gamma_ub : float
        The upper bound imposed on every ``gamma_i``.
    actuators : list of int
        The selected (0-based) actuators.
    scheduled : bool
        Whether ``W`` depends on ``rho``.
    solver : str
        The solver name.
    status : str
        The solver's status string.
    solver_time : float
        Time inside the solver [s] (as the solver reports it, else the time
        of ``Solve``), summed over the attempts when a retry was needed.
    wall_time : float
        Time of the whole call [s], building the program and checking the
        answer included.
    num_variables : int
        Decision variables in the program.
    num_lmi_constraints : int
        LMI constraints in the program.
    iterations : int or None
        Solver iterations of the successful attempt, when the solver
        reports them.
    scaling : float
        The state scaling ``t`` of the attempt that succeeded (the LMIs were
        solved in the coordinates ``x = t x~``; 1.0 if no retry was
        needed). ``X``, ``W`` and ``Z`` are always in the model's own
        coordinates.
    """

    X: np.ndarray
    W: np.ndarray
    gammas: np.ndarray
    Z: np.ndarray | None
    objective: float
    norm: str
    gamma0: float
    gamma_ub: float
    actuators: list
    scheduled: bool
    solver: str
    status: str
    solver_time: float
    wall_time: float
    num_variables: int
    num_lmi_constraints: int
    iterations: int | None
    scaling: float

    def gain(self, rho=()):
        """The gain ``K(rho) = W(rho) X^-1``, shape ``(nu, nx)``.

        Parameters
        ----------
        rho : array_like, shape (p,)
            Parameter value, ``p = W.shape[0] - 1`` (empty for a robust or
            LTI design). It is used as given, not clipped to the box.

        Returns
        -------
        numpy.ndarray, shape (nu, nx)
        """
        r = np.asarray(rho, dtype=float).reshape(-1)
        if r.size != self.W.shape[0] - 1:
            raise ValueError(
                f"rho must have {self.W.shape[0] - 1} entries, got {r.size}"
            )
        Wr = self.W[0] + np.tensordot(r, self.W[1:], axes=1)
        return np.linalg.solve(self.X, Wr.T).T


def available_solvers():
    """The SDP solver names usable here (installed and, for MOSEK, licensed).

    Returns
    -------
    list of str
        A subset of ``["clarabel", "mosek", "scs", "csdp"]``.
    """
    return [n for n, cls in _SOLVERS.items() if _usable(cls())]


def _usable(solver):
    return bool(solver.available() and solver.enabled())


def _make_solver(name):
    if not isinstance(name, str) or name.lower() not in _SOLVERS:
        raise SolverUnavailableError(
            f"solver must be one of the Drake SDP solvers "
            f"{list(_SOLVERS)}, got {name!r}; available here: "
            f"{available_solvers()}",
            available=available_solvers(),
        )
    name = name.lower()
    solver = _SOLVERS[name]()
    if not _usable(solver):
        why = "not built into this Drake" if not solver.available() else (
            "not enabled (MOSEK needs a license: MOSEKLM_LICENSE_FILE)"
        )
        raise SolverUnavailableError(
            f"solver {name!r} is {why}; available here: "
            f"{available_solvers()}",
            available=available_solvers(),
        )
    return name, solver


# ---------------------------------------------------------------------------
# Affine matrix functions of the decision vector.


class _Affine:
    """``const + sum_k v[k] coef[k]`` for the decision vector ``v``."""

    __slots__ = ("const", "coef")

    def __init__(self, const, coef):
        self.const = const
        self.coef = coef

    @classmethod
    def constant(cls, M, n):
        M = np.asarray(M, dtype=float)
        return cls(M, np.zeros((n,) + M.shape))

    @property
    def shape(self):
        return self.const.shape

    def __add__(self, other):
        return _Affine(self.const + other.const, self.coef + other.coef)

    def __neg__(self):
        return _Affine(-self.const, -self.coef)

    @property
    def T(self):
        return _Affine(self.const.T, self.coef.transpose(0, 2, 1))

    def lmul(self, M):
        """``M @ self``."""
        return _Affine(M @ self.const, np.matmul(M, self.coef))

    def rmul(self, M):
        """``self @ M``."""
        return _Affine(self.const @ M, np.matmul(self.coef, M))

    def he(self):
        """``He(self) = self + self^T``."""
        return self + self.T


def _rows(M, idx):
    """Rows ``idx`` of an _Affine."""
    return _Affine(M.const[idx], M.coef[:, idx])


def _sub(M, rows, cols):
    """The sub-block ``M[rows][:, cols]`` of an _Affine."""
    return _Affine(M.const[np.ix_(rows, cols)], M.coef[:, rows][:, :, cols])


def _block(rows, n):
    """Assembles a symmetric block matrix of _Affine (None = zero block).

    Only the blocks on and below the diagonal are read; the upper ones are
    their transposes.
    """
    sizes = [rows[i][i].shape[0] for i in range(len(rows))]
    offs = np.concatenate([[0], np.cumsum(sizes)])
    m = int(offs[-1])
    const = np.zeros((m, m))
    coef = np.zeros((n, m, m))
    for i in range(len(rows)):
        for j in range(i + 1):
            blk = rows[i][j]
            if blk is None:
                continue
            si = slice(offs[i], offs[i + 1])
            sj = slice(offs[j], offs[j + 1])
            const[si, sj] = blk.const
            coef[:, si, sj] = blk.coef
            if i != j:
                const[sj, si] = blk.const.T
                coef[:, sj, si] = blk.coef.transpose(0, 2, 1)
    return _Affine(const, coef)


class _Layout:
    """Index layout of the decision vector ``v = [x; w; gamma; z; h; g]``.

    ``x`` holds the upper triangle of ``X`` (row-major), ``w`` the entries
    ``W_j[a, c]`` for ``j`` in ``0..pw``, selected actuator ``a``, column
    ``c``; ``gamma`` one bound per selected actuator; ``z`` the upper
    triangle of ``Z`` (H2); ``h`` the upper triangles of the per-actuator
    Gram bounds ``G_a`` (scheduled W only, see ``_build``); ``g`` is
    ``gamma0`` itself (minimum-gamma0 H-infinity problems only).
    """

    def __init__(self, *, nx, nu, nz, selected, pw, with_z, with_g, gram):
        self.nx, self.nu, self.nz = nx, nu, nz
        self.selected = list(selected)
        self.ns = len(self.selected)
        self.pw = pw
        nsym = nx * (nx + 1) // 2
        nw = (1 + pw) * self.ns * nx
        nzs = nz * (nz + 1) // 2 if with_z else 0
        self.ng = (pw + 1) * (pw + 2) // 2 if gram else 0
        self.sx = slice(0, nsym)
        self.sw = slice(nsym, nsym + nw)
        self.sgam = slice(nsym + nw, nsym + nw + self.ns)
        self.sz = slice(self.sgam.stop, self.sgam.stop + nzs)
        self.sh = slice(self.sz.stop, self.sz.stop + self.ns * self.ng)
        self.ig = self.sh.stop if with_g else None
        self.n = self.sh.stop + (1 if with_g else 0)
        self.iu = np.triu_indices(nx)
        self.iuz = np.triu_indices(nz)
        # Basis of the symmetric X (and Z, G): E_k = e_a e_b^T + e_b e_a^T.
        self.EX = _sym_basis(nx)
        self.EZ = _sym_basis(nz) if with_z else None
        self.EG = _sym_basis(pw + 1) if gram else None

    def X(self):
        """X as an _Affine of v."""
        coef = np.zeros((self.n, self.nx, self.nx))
        coef[self.sx] = self.EX
        return _Affine(np.zeros((self.nx, self.nx)), coef)

    def Z(self):
        coef = np.zeros((self.n, self.nz, self.nz))
        coef[self.sz] = self.EZ
        return _Affine(np.zeros((self.nz, self.nz)), coef)

    def W(self, r):
        """W(rho) (``nu x nx``, zero rows for unselected actuators)."""
        w = np.concatenate([[1.0], np.asarray(r, dtype=float)[: self.pw]])
        coef = np.zeros((self.n, self.nu, self.nx))
        blk = coef[self.sw].reshape(1 + self.pw, self.ns, self.nx,
                                    self.nu, self.nx)
        for j in range(1 + self.pw):
            for s, a in enumerate(self.selected):
                blk[j, s, :, a, :] = w[j] * np.eye(self.nx)
        return _Affine(np.zeros((self.nu, self.nx)), coef)

    def row_W(self, r, s):
        """row_s(W(rho)) of the s-th selected actuator (``1 x nx``)."""
        w = np.concatenate([[1.0], np.asarray(r, dtype=float)[: self.pw]])
        return self.W_rows(s).lmul(w.reshape(1, -1))

    def W_rows(self, s):
        """``[w_0; w_1; ...; w_pw]`` of the s-th selected actuator: row s of
        ``W_0, W_1, ...`` stacked, ``(1 + pw) x nx``."""
        coef = np.zeros((self.n, 1 + self.pw, self.nx))
        blk = coef[self.sw].reshape(1 + self.pw, self.ns, self.nx,
                                    1 + self.pw, self.nx)
        for j in range(1 + self.pw):
            blk[j, s, :, j, :] = np.eye(self.nx)
        return _Affine(np.zeros((1 + self.pw, self.nx)), coef)

    def G(self, s):
        """The Gram bound ``G_s`` (``(1 + pw) x (1 + pw)``)."""
        m = 1 + self.pw
        coef = np.zeros((self.n, m, m))
        start = self.sh.start + s * self.ng
        coef[start:start + self.ng] = self.EG
        return _Affine(np.zeros((m, m)), coef)

    def scalar(self, index, coefficient=1.0):
        coef = np.zeros((self.n, 1, 1))
        coef[index, 0, 0] = coefficient
        return _Affine(np.zeros((1, 1)), coef)

    def scaled_identity(self, index, size, coefficient):
        """``coefficient * v[index] * I`` of the given size."""
        coef = np.zeros((self.n, size, size))
        coef[index] = coefficient * np.eye(size)
        return _Affine(np.zeros((size, size)), coef)

    def z_diagonal(self):
        """Indices in v of the diagonal entries of Z."""
        diag = self.iuz[0] == self.iuz[1]
        return np.arange(self.sz.start, self.sz.stop)[diag]

    def unpack(self, v):
        X = np.zeros((self.nx, self.nx))
        X[self.iu] = v[self.sx]
        X = X + np.triu(X, 1).T
        W = np.zeros((1 + self.pw, self.nu, self.nx))
        W[:, self.selected, :] = v[self.sw].reshape(
            1 + self.pw, self.ns, self.nx
        )
        gammas = np.zeros(self.nu)
        gammas[self.selected] = v[self.sgam]
        Z = None
        if self.EZ is not None:
            Z = np.zeros((self.nz, self.nz))
            Z[self.iuz] = v[self.sz]
            Z = Z + np.triu(Z, 1).T
        return X, W, gammas, Z


def _sym_basis(n):
    iu = np.triu_indices(n)
    E = np.zeros((len(iu[0]), n, n))
    k = np.arange(len(iu[0]))
    E[k, iu[0], iu[1]] = 1.0
    E[k, iu[1], iu[0]] = 1.0
    return E


# ---------------------------------------------------------------------------
# Validation.


def _check_positive(name, value, *, allow_inf=False):
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name} must be a positive number, got {value!r}"
        ) from None
    if math.isnan(x) or x <= 0 or (math.isinf(x) and not allow_inf):
        raise ValueError(
            f"{name} must be positive and finite, got {value!r}"
        )
    return x


def _check_common(model, norm, actuators, scheduled):
    if not isinstance(model, AffineLpvModel):
        raise ValueError(
            f"model must be an AffineLpvModel, got {type(model).__name__}"
        )
    if norm not in _NORMS:
        raise ValueError(f"norm must be one of {_NORMS}, got {norm!r}")
    if not isinstance(scheduled, bool | np.bool_):
        raise ValueError(f"scheduled must be True or False, got {scheduled!r}")
    if actuators is None:
        selected = list(range(model.nu))
    else:
        try:
            selected = [int(a) for a in actuators]
        except (TypeError, ValueError):
            raise ValueError(
                f"actuators must be a sequence of 0-based ints, got "
                f"{actuators!r}"
            ) from None
        if any(a != b for a, b in zip(selected, actuators, strict=True)):
            raise ValueError(f"actuators must be integers, got {actuators!r}")
        bad = [a for a in selected if a < 0 or a >= model.nu]
        if bad:
            raise ValueError(
                f"actuators must be 0-based indices below nu = {model.nu}, "
                f"got {bad}"
            )
        if len(set(selected)) != len(selected):
            raise ValueError(f"actuators has repeated entries: {selected}")
        selected = sorted(selected)
    if norm == "h2" and np.any(model.Dw != 0):
        raise ValueError(
            "norm='h2' needs Dw = 0 (a nonzero feedthrough from w to z makes "
            "the H2 norm infinite); the model has a nonzero Dw"
        )
    pw = model.num_params if (scheduled and not model.is_lti) else 0
    if pw and (model.depends_on_parameter("Bu")
               or model.depends_on_parameter("Du")):
        raise ValueError(
            "scheduled=True needs Bu and Du independent of rho: Bu(rho) "
            "W(rho) would be quadratic in rho and the vertices of the box "
            "would not suffice; use scheduled=False"
        )
    return selected, pw


def _check_weights(weights, nu, selected, actuators):
    """alpha of the (sorted) selected actuators; a short weights vector
    follows the order in which `actuators` lists them."""
    if weights is None:
        return np.ones(len(selected))
    try:
        a = np.asarray(weights, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(
            f"weights must be a sequence of positive numbers, got {weights!r}"
        ) from None
    if a.size == nu:
        a = a[selected]
    elif a.size == len(selected):
        given = selected if actuators is None else [int(i) for i in actuators]
        a = np.array([a[given.index(i)] for i in selected])
    else:
        raise ValueError(
            f"weights must have nu = {nu} or len(actuators) = "
            f"{len(selected)} entries, got {a.size}"
        )
    if not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise ValueError(
            f"weights must be positive and finite, got {a.tolist()}"
        )
    return a


@dataclass
class _Lmi:
    """One LMI ``M(v) <= -delta I`` (imposed) or only checked (implied)."""

    name: str
    M: _Affine
    delta: float
    imposed: bool = True


@dataclass
class _Problem:
    """Everything needed to pose, solve and check one LMI program."""

    layout: _Layout
    lmis: list  # of _Lmi
    linear: list  # of (name, a, b, delta): a . v <= b - delta
    cost: np.ndarray  # linear cost on v
    gamma_ub: float


# ---------------------------------------------------------------------------
# Building the LMIs.


def _vertex_list(model):
    """Vertices at which the LMIs are imposed (one if nothing varies)."""
    if model.is_lti:
        return model.rho_lower.reshape(1, -1)
    return model.vertices()


def _in_coordinates(model, t):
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
    )


def _data_scale(lmis):
    """The largest |entry| of the constant and coefficient matrices."""
    return max(
        max(float(np.max(np.abs(lmi.M.const), initial=0.0)),
            float(np.max(np.abs(lmi.M.coef), initial=0.0)))
        for lmi in lmis
    )


def _build(model, *, norm, gamma0, gamma_ub, alpha, selected, pw, eps,
           minimise_gamma0=False):
    """Poses Theorem 1 or 2 (or the minimum-gamma0 problem) as _Lmi's."""
    nx, nu, nz, nw = model.nx, model.nu, model.nz, model.nw
    red = _REDUCTIONS
    gram = red["gram"] and pw > 0
    lay = _Layout(nx=nx, nu=nu, nz=nz, selected=selected, pw=pw,
                  with_z=(norm == "h2"), with_g=minimise_gamma0 and
                  norm == "hinf", gram=gram)
    n = lay.n
    dep = model.depends_on_parameter
    # Which blocks vary over the box (the others are imposed once).
    varies_he = pw > 0 or dep("A") or dep("Bu")
    varies_f = dep("Cz") or dep("Du") or (pw > 0 and np.any(model.Du))
    varies_bw = dep("Bw") or dep("Dw")
    bw_const = not dep("Bw")
    eliminated = (red["eliminate_w"] and norm == "hinf" and not varies_bw
                  and not minimise_gamma0)
    # With gamma0 <= 1 the Gramian bound is implied by the (1, 1) block of
    # the eliminated bounded-real LMI: He + Bw Bw^T/gamma0 <= -delta I and
    # Bw Bw^T/gamma0 >= Bw Bw^T.
    gramian_implied = red["drop_implied"] and eliminated and gamma0 <= 1.0
    # z rows without u (Du = 0 and Cz constant over the box), and the rest.
    no_u = ~np.any(model.Du != 0, axis=(0, 2)) & ~np.any(model.Cz[1:] != 0,
                                                         axis=(0, 2))
    s0, s1 = np.flatnonzero(no_u), np.flatnonzero(~no_u)
    X = lay.X()
    lmis = []
    linear = []  # (name, a, b, delta): a . v <= b - delta
    for k, r in enumerate(_vertex_list(model)):
        m = model.evaluate(r)
        W = lay.W(r)
        first = k == 0
        tag = f" at vertex {k}"
        HE = (X.lmul(m.A) + W.lmul(m.Bu)).he()  # He(M) = M + M^T
        F = X.lmul(m.Cz) + W.lmul(m.Du)  # Cz X + Du W
        if norm == "hinf" and (first or varies_he or varies_f or varies_bw):
            if eliminated:
                # Theorem 1's bounded-real LMI with the constant -gamma0 I
                # block of w eliminated by a Schur complement (exact, since
                # -gamma0 I < 0):
                #   [[He + Bw Bw^T/g, F^T + Bw Dw^T/g],
                #    [*, -g I + Dw Dw^T/g]] < 0.
                g = gamma0
                Bw, Dw = m.Bw, m.Dw
                B11 = HE + _Affine.constant(Bw @ Bw.T / g, n)
                B21 = F + _Affine.constant(Dw @ Bw.T / g, n)
                B22 = _Affine.constant(-g * np.eye(nz) + Dw @ Dw.T / g, n)
                M = _block([[B11], [B21, B22]], n)
            else:
                # Theorem 1 as written: affine in gamma0 (a variable when
                # minimising it) and in a rho-dependent Bw, Dw.
                if minimise_gamma0:
                    G_w = lay.scaled_identity(lay.ig, nw, -1.0)
                    G_z = lay.scaled_identity(lay.ig, nz, -1.0)
                else:
                    G_w = _Affine.constant(-gamma0 * np.eye(nw), n)
                    G_z = _Affine.constant(-gamma0 * np.eye(nz), n)
                M = _block(
                    [
                        [HE],
                        [_Affine.constant(m.Bw.T, n), G_w],
                        [F, _Affine.constant(m.Dw, n), G_z],
                    ],
                    n,
                )
            lmis.append(_Lmi("bounded-real LMI" + tag, M, 0.0))
        if norm == "h2" and (first or varies_f):
            # Theorem 2: [[-Z, Cz X + Du W], [*, -X]] < 0 (row form: Z is
            # nz x nz and Z > F X^-1 F^T, so tr(Z) bounds the H2 norm).
            M = _block([[-lay.Z()], [F.T, -X]], n)
            if red["h2_congruence"] and s0.size:
                lmis.append(_Lmi("H2 output LMI" + tag, M, 0.0,
                                 imposed=False))
                # Rows z0 = C0 x with no u (Du = 0, C0 constant) and the
                # others z1, F = [C0 X; F1]: the congruence z0 <- z0 + C0 x
                # turns it into the equivalent
                #   [[-Z00 + C0 X C0^T, -Z01 + C0 F1^T, 0],
                #    [*, -Z11, F1], [0, F1^T, -X]] < 0,
                # whose zero (z0, x) block splits it into two cliques.
                Z = lay.Z()
                C0 = m.Cz[s0]
                F1 = _rows(F, s1)
                B00 = -_sub(Z, s0, s0) + X.lmul(C0).rmul(C0.T)
                B10 = -_sub(Z, s1, s0) + F1.rmul(C0.T)
                M = _block([[B00], [B10, -_sub(Z, s1, s1)],
                            [None, F1.T, -X]], n)
            lmis.append(_Lmi("H2 output LMI" + tag, M, 0.0))
        if first or varies_he or dep("Bw"):
            # Gramian bound He(A X + Bu W) + Bw Bw^T < 0: X is above the
            # controllability Gramian, so gamma_i bounds ||G_{w->u_i}||^2.
            if bw_const:
                G = HE + _Affine.constant(m.Bw @ m.Bw.T, n)
            else:
                # Schur form, affine in a rho-dependent Bw.
                G = _block([[HE], [_Affine.constant(m.Bw.T, n),
                                   _Affine.constant(-np.eye(nw), n)]], n)
            lmis.append(_Lmi("Gramian bound" + tag, G, 0.0,
                             imposed=not gramian_implied))
        for s_, a in enumerate(selected):
            # Per-actuator blocks [[-gamma_i, row_i(W(rho))], [*, -X]] < 0.
            # rho enters only through a scheduled W; then they are implied
            # by the Gram form below and only checked.
            if not (first or pw):
                continue
            gam = lay.scalar(lay.sgam.start + s_)
            P = _block([[-gam], [lay.row_W(r, s_).T, -X]], n)
            if gram:
                lmis.append(_Lmi(f"actuator {a} LMI" + tag, P, 0.0,
                                 imposed=False))
                # r^T G_a r <= gamma_a - delta, r = [1; rho] (linear).
                rr = np.concatenate([[1.0], r[:pw]])
                row = np.zeros(n)
                start = lay.sh.start + s_ * lay.ng
                row[start:start + lay.ng] = np.einsum(
                    "i,kij,j->k", rr, lay.EG, rr)
                row[lay.sgam.start + s_] = -1.0
                linear.append((f"actuator {a} Gram bound" + tag, row, 0.0))
            else:
                where = tag if pw else ""
                lmis.append(_Lmi(f"actuator {a} LMI" + where, P, 0.0))
    if gram:
        # Scheduled W: with w_a(rho) = r^T What_a, What_a = [w_a0; ...;
        # w_ap] and r = [1; rho], the 2**p per-actuator blocks are replaced
        # by one LMI [[-G_a, What_a], [*, -X]] < 0 (G_a > What_a X^-1
        # What_a^T) and 2**p linear r^T G_a r < gamma_a. Exact: the new
        # constraints give w_a X^-1 w_a^T <= r^T G_a r < gamma_a, and from
        # the old ones G_a = What_a X^-1 What_a^T + e I works for a small
        # e > 0.
        for s_, a in enumerate(selected):
            P = _block([[-lay.G(s_)], [lay.W_rows(s_).T, -X]], n)
            lmis.append(_Lmi(f"actuator {a} Gram LMI", P, 0.0))
    if (not selected and norm == "hinf") or not red["drop_implied"]:
        # X > 0 is otherwise implied by the -X block of the per-actuator
        # (and H2 output) LMIs.
        lmis.append(_Lmi("X > 0", -X, 0.0))
    cost = np.zeros(n)
    if minimise_gamma0:
        if norm == "hinf":
            cost[lay.ig] = 1.0
        else:
            cost[lay.z_diagonal()] = 1.0  # tr(Z)
    elif selected:
        # Weights normalised to max 1: an exact rescaling of the objective.
        cost[lay.sgam] = alpha / np.max(alpha)
    if norm == "h2" and not minimise_gamma0:
        row = np.zeros(n)
        row[lay.z_diagonal()] = 1.0
        linear.append(("tr(Z) < gamma0^2", row, gamma0**2))
    # One margin for every imposed LMI and linear inequality: solvers meet
    # their tolerances relative to the whole problem's data and solution,
    # so a margin relative to one LMI's data can be below the solver's
    # error (measured on the wing's per-actuator Gram LMIs, whose data is
    # O(1) but whose G is O(gamma)). The price: an LMI with a -X block
    # forces X >= delta I, which is felt when X is small (see
    # minimum_gamma0).
    delta = eps * max(1.0, _data_scale(lmis))
    for lmi in lmis:
        lmi.delta = delta if lmi.imposed else 0.0
    linear = [(name, a, b, delta) for name, a, b in linear]
    return _Problem(layout=lay, lmis=lmis, linear=linear, cost=cost,
                    gamma_ub=gamma_ub)


# ---------------------------------------------------------------------------
# Solving and checking.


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
        tol = _STRICT * max(1.0, float(np.max(np.abs(M))))
        if not lam < -tol:
            bad.append(f"{lmi.name}: max eigenvalue {lam:.3g} (must be "
                       f"< 0; imposed <= {-lmi.delta:.3g})")
    lay = problem.layout
    gam = v[lay.sgam]
    if gam.size and not np.max(gam) <= problem.gamma_ub * (1 + 1e-7):
        bad.append(f"gamma_i <= gamma_ub = {problem.gamma_ub:g}: max gamma_i "
                   f"= {np.max(gam):.9g}")
    for name, a, b, d in problem.linear:
        val = float(a @ v)
        if not val < b - _STRICT * max(1.0, abs(b)):
            bad.append(f"{name}: {val:.9g} not below {b:.9g} (imposed "
                       f"<= {b - d:.9g})")
    return bad


def _solver_stats(name, result, elapsed):
    d = result.get_solver_details()
    if name == "clarabel":
        return d.status, float(d.solve_time), int(d.iterations)
    if name == "scs":
        # Drake reports SCS's times in milliseconds.
        t = (d.scs_setup_time + d.scs_solve_time) / 1e3
        return f"scs_status {d.scs_status}", float(t), int(d.iter)
    if name == "mosek":
        return (f"rescode {d.rescode}, solution_status {d.solution_status}",
                float(d.optimizer_time), None)
    return f"return_code {d.return_code}", float(elapsed), None


# Defaults given to each solver (the caller's solver_options override them).
_DEFAULT_OPTIONS = {
    # Clarabel decomposes the sparse bounded-real LMIs into cliques; its
    # "compact" form of that decomposition stalls with NumericalError on the
    # wing (2 vertices suffice to trigger it), the standard form converges.
    # (Drake 1.51 ignores chordal_decomposition_enable.)
    "clarabel": {"chordal_decomposition_compact": 0},
    # SCS's default accuracy (1e-4) is far from the LMI margins.
    "scs": {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iters": 200000},
    "csdp": {},
    "mosek": {},
}


def _options(name, solver, solver_options):
    opts = SolverOptions()
    sid = solver.solver_id()
    for k, val in _DEFAULT_OPTIONS[name].items():
        opts.SetOption(sid, k, val)
    if solver_options is None:
        return opts
    if isinstance(solver_options, SolverOptions):
        # Keep the common options and those of this solver (options meant
        # for other solvers are ignored, as Drake does).
        for who, entries in solver_options.options.items():
            for k, val in entries.items():
                if who == "Drake":
                    opts.SetOption(getattr(CommonSolverOption, k), val)
                elif who == sid.name():
                    opts.SetOption(sid, k, val)
        return opts
    if not isinstance(solver_options, dict):
        raise ValueError(
            "solver_options must be a pydrake SolverOptions or a dict of "
            f"{name} option names to values, got "
            f"{type(solver_options).__name__}"
        )
    for k, val in solver_options.items():
        if isinstance(k, CommonSolverOption):
            opts.SetOption(k, val)
        else:
            opts.SetOption(sid, str(k), int(val) if isinstance(val, bool)
                           else val)
    return opts


@dataclass
class _Attempt:
    problem: _Problem
    v: np.ndarray | None  # the solution in the scaled coordinates
    status: str
    result: SolutionResult
    solver_time: float
    iterations: int | None
    num_variables: int
    num_lmis: int
    violations: list
    scaling: float

    @property
    def ok(self):
        return (self.v is not None and not self.violations
                and self.result == SolutionResult.kSolutionFound)

    def unpack(self):
        """(X, W, gammas, Z) in the model's own coordinates."""
        X, W, gammas, Z = self.problem.layout.unpack(self.v)
        t = self.scaling
        return t * t * X, t * W, gammas, Z


# Retries on numerical failure: state scalings x = t x~ tried in turn
# (first-attempt failures on the wing were cured by t = 0.3), and a larger
# LMI margin when the solver's point misses the margin.
_STATE_SCALINGS = (1.0, 0.3, 3.0)
_MARGIN_GROWTH = 100.0


def _solve(model, build_kw, name, solver, opts, on_failure=None):
    """Solves with retries; returns the first good _Attempt, else the last.

    An infeasibility verdict is returned at once (scaling does not change
    it; the caller finds out which bound fails). ``on_failure`` is called
    once, after the first failed attempt, and may raise (an infeasible
    specification often ends in a numerical failure rather than a
    certificate of infeasibility); not after a converged point that only
    misses the margin.
    """
    eps = _EPS[name]
    last = None
    spent = 0.0  # solver time of all attempts
    queue = [(t, 1.0) for t in _STATE_SCALINGS]
    grown = False
    while queue:
        t, growth = queue.pop(0)
        problem = _build(_in_coordinates(model, t), eps=eps * growth,
                         **build_kw)
        prog, v, count = _to_program(problem)
        t0 = time.perf_counter()
        result = solver.Solve(prog, None, opts)
        elapsed = time.perf_counter() - t0
        status, stime, iters = _solver_stats(name, result, elapsed)
        spent += stime
        stime = spent
        res = result.get_solution_result()
        if res in _INFEASIBLE:
            return _Attempt(problem, None, status, res, stime, iters,
                            prog.num_vars(), count, [], t)
        x = result.GetSolution(v)
        if np.all(np.isfinite(x)):
            viol = _violations(problem, x)
        else:
            x, viol = None, ["the solver returned non-finite values"]
        last = _Attempt(problem, x, status, res, stime, iters,
                        prog.num_vars(), count, viol, t)
        if last.ok:
            return last
        if on_failure is not None and not result.is_success():
            # (A converged point that misses the margin is no sign of an
            # infeasible specification.)
            on_failure()
            on_failure = None
        if result.is_success() and x is not None and not grown:
            # The solver converged but not to within the margin: a larger
            # margin, same coordinates, once.
            grown = True
            queue.insert(0, (t, _MARGIN_GROWTH))
    return last


def _failure(name, attempt, what):
    detail = "; ".join(attempt.violations[:3]) if attempt.violations else ""
    msg = (
        f"{what}: solver {name!r} failed, also after retries with the state "
        f"scalings x = t x~, t in {list(_STATE_SCALINGS)}, and a "
        f"{_MARGIN_GROWTH:g}x larger LMI margin; last status "
        f"{attempt.status!r} ({attempt.result.name})"
    )
    if detail:
        msg += f"; the returned point violates: {detail}"
    return SolverFailureError(msg, status=attempt.status)


# ---------------------------------------------------------------------------
# Public entry points.


def minimum_gamma0(model, *, norm, gamma_ub, actuators=None, scheduled=True,
                   solver="clarabel"):
    """The smallest ``gamma0`` achievable with every ``gamma_i <= gamma_ub``.

    Solves Theorem 1 with ``gamma0`` as a decision variable in the
    un-eliminated bounded-real LMI (which is affine in ``gamma0``), or
    Theorem 2 minimising ``tr(Z)``, keeping the Gramian bound and the
    per-actuator blocks.

    Parameters
    ----------
    model : AffineLpvModel
        The plant.
    norm : {"hinf", "h2"}
        The performance norm.
    gamma_ub : float
        Upper bound on every ``gamma_i`` (``inf`` allowed: no bound).
    actuators : sequence of int, optional
        The 0-based actuators allowed (default: all).
    scheduled : bool, optional
        Scheduled ``W(rho)`` (default) or constant ``W``.
    solver : str, optional
        A Drake SDP solver name (see :func:`available_solvers`).

    Returns
    -------
    float
        The infimum of ``gamma0`` up to the solver's accuracy and the LMI
        margin: the value is that of a point meeting every LMI with the
        margin, so designs exist for every larger ``gamma0``. Where the
        infimum is approached only as ``X`` turns singular, the margin
        (``X >= delta I``) raises it by up to a few percent.

    Raises
    ------
    InfeasibleSpecificationError
        With ``bound="gamma_ub"`` when no design meets the constraints.
    SolverFailureError
        When the solver fails numerically.
    ValueError
        For invalid arguments.
    """
    selected, pw = _check_common(model, norm, actuators, scheduled)
    gamma_ub = _check_positive("gamma_ub", gamma_ub, allow_inf=True)
    name, slv = _make_solver(solver)
    kw = dict(norm=norm, gamma0=1.0, gamma_ub=gamma_ub,
              alpha=np.ones(len(selected)), selected=selected, pw=pw,
              minimise_gamma0=True)
    att = _solve(model, kw, name, slv, _options(name, slv, None))
    if att.v is None and att.result in _INFEASIBLE:
        raise InfeasibleSpecificationError(
            f"gamma_ub = {gamma_ub:g} is infeasible: no {norm} design with "
            f"every gamma_i <= gamma_ub (actuators {selected}) meets the "
            f"Gramian bound and per-actuator LMIs for any gamma0 (the "
            f"solver reports {att.status!r}); increase gamma_ub or add "
            f"actuators",
            bound="gamma_ub",
            requested=gamma_ub,
        )
    if not att.ok:
        raise _failure(name, att, "minimum gamma0")
    # This is a gamma0 of a point that satisfies every LMI with the margin:
    # achievable. When the infimum is approached only as X turns singular
    # (the wing's H2 with z = x), the margin X >= delta I moves it (there
    # 0.0844 against 0.0808 with a 100x smaller margin).
    return _gamma0_of(att, norm)


def _gamma0_of(att, norm):
    """gamma0 of a minimum-gamma0 solution (the variable, or sqrt tr Z)."""
    lay = att.problem.layout
    if norm == "hinf":
        return float(att.v[lay.ig])
    return float(math.sqrt(max(np.sum(att.v[lay.z_diagonal()]), 0.0)))


def solve_sparse_lmi(model, *, norm, gamma0, gamma_ub, weights=None,
                     actuators=None, scheduled=True, solver="clarabel",
                     solver_options=None):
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
        ``"clarabel"`` (default), ``"mosek"`` (when licensed), ``"scs"`` or
        ``"csdp"``.
    solver_options : dict or pydrake.solvers.SolverOptions, optional
        Options for the solver (dict keys: the solver's option names, or
        ``CommonSolverOption`` values), applied over the defaults here.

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
    ValueError
        For invalid arguments (naming the argument).

    Examples
    --------
    >>> import numpy as np
    >>> from drake_sparse.lpv import AffineLpvModel
    >>> m = AffineLpvModel(A=np.zeros((1, 1)), Bu=np.ones((1, 1)),
    ...     Bw=np.ones((1, 1)), Cz=np.array([[1.0], [0.0]]),
    ...     Du=np.array([[0.0], [1.0]]), Dw=np.zeros((2, 1)))
    >>> sol = solve_sparse_lmi(m, norm="h2", gamma0=2.0, gamma_ub=10.0)
    >>> bool(sol.gain()[0, 0] < 0)
    True
    """
    t_start = time.perf_counter()
    selected, pw = _check_common(model, norm, actuators, scheduled)
    gamma0 = _check_positive("gamma0", gamma0)
    gamma_ub = _check_positive("gamma_ub", gamma_ub, allow_inf=True)
    alpha = _check_weights(weights, model.nu, selected, actuators)
    name, slv = _make_solver(solver)
    opts = _options(name, slv, solver_options)
    kw = dict(norm=norm, gamma0=gamma0, gamma_ub=gamma_ub, alpha=alpha,
              selected=selected, pw=pw)
    spec = dict(norm=norm, gamma0=gamma0, gamma_ub=gamma_ub,
                actuators=selected, scheduled=scheduled, solver=name)

    diagnosed = []

    def diagnose():
        # Only an infeasible specification is reported from here; when the
        # minimum-gamma0 solve itself fails, the retries go on.
        diagnosed.append(True)
        try:
            _compare_with_minimum(model, **spec)
        except SolverFailureError:
            pass

    att = _solve(model, kw, name, slv, opts, on_failure=diagnose)
    if att.v is None and att.result in _INFEASIBLE:
        g_min = _compare_with_minimum(model, **spec)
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
        raise _failure(name, att, f"{norm} synthesis with gamma0 = "
                                  f"{gamma0:g}, gamma_ub = {gamma_ub:g}")
    X, W, gammas, Z = att.unpack()
    return LmiSolution(
        X=X,
        W=W,
        gammas=gammas,
        Z=Z,
        objective=float(alpha @ gammas[selected]),
        norm=norm,
        gamma0=gamma0,
        gamma_ub=gamma_ub,
        actuators=selected,
        scheduled=bool(scheduled),
        solver=name,
        status=att.status,
        solver_time=att.solver_time,
        wall_time=time.perf_counter() - t_start,
        num_variables=att.num_variables,
        num_lmi_constraints=att.num_lmis,
        iterations=att.iterations,
        scaling=att.scaling,
    )


def _compare_with_minimum(model, *, norm, gamma0, gamma_ub, actuators,
                          scheduled, solver):
    """Raises InfeasibleSpecificationError when ``gamma0`` (or ``gamma_ub``)
    cannot be met; else returns the minimum gamma0."""
    g_min = minimum_gamma0(model, norm=norm, gamma_ub=gamma_ub,
                           actuators=actuators, scheduled=scheduled,
                           solver=solver)  # raises for gamma_ub itself
    label = "H-infinity" if norm == "hinf" else "H2"
    if gamma0 <= g_min * (1 + 1e-3):
        raise InfeasibleSpecificationError(
            f"gamma0 = {gamma0:g} cannot be met: with gamma_ub = "
            f"{gamma_ub:g} and actuators {actuators} the smallest feasible "
            f"{label} bound is gamma0 = {g_min:.6g} (an infimum: ask for a "
            f"little more), or increase gamma_ub",
            bound="gamma0",
            requested=gamma0,
            feasible_gamma0=g_min,
        )
    return g_min
