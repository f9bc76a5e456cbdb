"""A MathematicalProgram read into solver-neutral conic data.

The direct solver adapters (:mod:`drake_sparse.solvers.clarabel_solver`,
:mod:`drake_sparse.solvers.cvxopt_solver`) hand a program to a conic solver
without Drake. Both read it here, into :class:`ConicData`:

    minimise ``q^T x + const``  subject to
    ``A_eq x = b_eq``, ``G_l x <= h_l``, and for every PSD block
    ``F_0 + sum_k x_k F_k >= 0``,

each block stored by the entries ``(i, j)``, ``i <= j``, of its upper
triangle, column by column (the order of Clarabel's ``PSDTriangleConeT``),
as the constant ``f0[p] = F_0[i_p, j_p]`` and the sparse coefficient matrix
``C[p, k] = F_k[i_p, j_p]`` (both symmetrised: ``(F + F^T) / 2``). Each
``F_k`` of the LMIs drake_sparse builds has only a few entries, so ``C`` is
very sparse; :mod:`drake_sparse.solvers.cvxopt_solver` exploits that.

Supported: linear costs; ``LinearConstraint`` and its subclasses
``BoundingBoxConstraint`` and ``LinearEqualityConstraint``;
``LinearMatrixInequalityConstraint`` and ``PositiveSemidefiniteConstraint``.
Anything else raises :class:`NotImplementedError` naming the type; a
non-finite entry raises :class:`NonFiniteDataError`. A bound beyond
``infinity`` (default 1e20, Clarabel's) is no constraint and is left out.
"""

from dataclasses import dataclass, field
from typing import cast

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike
from pydrake.solvers import (
    BoundingBoxConstraint,
    LinearConstraint,
    LinearCost,
    LinearMatrixInequalityConstraint,
    MathematicalProgram,
    PositiveSemidefiniteConstraint,
)

from drake_sparse.common.errors import (
    NonFiniteDataError,
    UnsupportedProgramError,
)

__all__ = [
    "ConicData",
    "PsdBlock",
    "read_program",
]

SUPPORTED = ("LinearConstraint, BoundingBoxConstraint, "
             "LinearEqualityConstraint, LinearMatrixInequalityConstraint, "
             "PositiveSemidefiniteConstraint")




@dataclass
class PsdBlock:
    """``F_0 + sum_k x_k F_k >= 0`` by its upper-triangle entries.

    Attributes
    ----------
    m : int
        The matrix size.
    i, j : numpy.ndarray of int
        The ``m (m + 1) / 2`` entries ``i <= j``, column by column.
    f0 : numpy.ndarray
        ``F_0[i, j]``.
    C : scipy.sparse.csr_matrix, shape (len(i), num_vars)
        ``C[p, k] = F_k[i_p, j_p]``.
    """

    m: int
    i: np.ndarray
    j: np.ndarray
    f0: np.ndarray
    C: sp.csr_matrix


@dataclass
class ConicData:
    """The conic form of a program (see the module docstring)."""

    n: int
    q: np.ndarray
    const: float
    A_eq: sp.csr_matrix
    b_eq: np.ndarray
    G_l: sp.csr_matrix
    h_l: np.ndarray
    blocks: list = field(default_factory=list)  # of PsdBlock


def upper_indices(m: int) -> tuple[np.ndarray, np.ndarray]:
    """``(i, j)``: the upper triangle of an ``m x m`` matrix, column by
    column."""
    j, i = np.tril_indices(m)  # (j, i) row-major lower = (i, j) col-major
    return i, j


def check_finite(what: str, *arrays: ArrayLike) -> None:
    """Raises :class:`NonFiniteDataError` unless every entry is finite."""
    for a in arrays:
        if not np.all(np.isfinite(a)):
            raise NonFiniteDataError(
                f"{what} has a non-finite entry (NaN or inf)")


class _Rows:
    """Rows ``a x (<=, =) b`` collected as COO triplets."""

    def __init__(self):
        self.r, self.c, self.v, self.b = [], [], [], []
        self.n = 0

    def add(self, A, b, cols):
        """Appends dense rows ``A`` (k x len(cols)) acting on ``cols``."""
        A = np.asarray(A, dtype=float)
        rr, cc = np.nonzero(A)
        self.r.append(rr + self.n)
        self.c.append(np.asarray(cols, dtype=np.int64)[cc])
        self.v.append(A[rr, cc])
        self.b.append(np.asarray(b, dtype=float).reshape(-1))
        self.n += A.shape[0]

    def matrix(self, n):
        def cat(xs, dt):
            return np.concatenate(xs).astype(dt) if xs else np.zeros(0, dt)
        M = sp.csr_matrix((cat(self.v, float), (cat(self.r, np.int64),
                                                cat(self.c, np.int64))),
                          shape=(self.n, n))
        M.sum_duplicates()
        M.eliminate_zeros()
        return M, cat(self.b, float)


def _linear_rows(prog, eq, ineq, binding, infinity):
    where = f"linear constraint {binding}"
    ev = binding.evaluator()
    cols = prog.FindDecisionVariableIndices(binding.variables())
    A = (np.eye(len(cols)) if isinstance(ev, BoundingBoxConstraint)
         else ev.GetDenseA())
    lb, ub = ev.lower_bound().copy(), ev.upper_bound().copy()
    lb[lb <= -infinity] = -np.inf
    ub[ub >= infinity] = np.inf
    check_finite(where, A)
    if np.any(np.isnan(lb)) or np.any(np.isnan(ub)):
        raise NonFiniteDataError(f"{where} has a NaN bound")
    same = lb == ub
    if np.any(same & ~np.isfinite(lb)):
        raise NonFiniteDataError(f"{where} has an infinite equality bound")
    if np.any(same):
        eq.add(A[same], ub[same], cols)
    up = ~same & np.isfinite(ub)
    if np.any(up):
        ineq.add(A[up], ub[up], cols)  # a x <= ub
    lo = ~same & np.isfinite(lb)
    if np.any(lo):
        ineq.add(-A[lo], -lb[lo], cols)  # -a x <= -lb


def _lmi_block(F0, Fk, cols, n):
    m = F0.shape[0]
    i, j = upper_indices(m)
    f0 = 0.5 * (F0[i, j] + F0[j, i])
    D = 0.5 * (Fk[:, i, j] + Fk[:, j, i])  # (k, ntri)
    kk, pp = np.nonzero(D)
    C = sp.csr_matrix((D[kk, pp], (pp, np.asarray(cols)[kk])),
                      shape=(len(i), n))
    C.sum_duplicates()
    return PsdBlock(m, i, j, f0, C)


def _psd_block(cols, n):
    """``S >= 0`` with ``S[i, j] = (x[cols[i, j]] + x[cols[j, i]]) / 2``."""
    m = cols.shape[0]
    i, j = upper_indices(m)
    k = len(i)
    rows = np.concatenate([np.arange(k), np.arange(k)])
    cc = np.concatenate([cols[i, j], cols[j, i]])
    C = sp.csr_matrix((np.full(2 * k, 0.5), (rows, cc)), shape=(k, n))
    C.sum_duplicates()
    return PsdBlock(m, i, j, np.zeros(k), C)


def read_program(
    prog: MathematicalProgram, who: str = "the solver", infinity: float = 1e20
) -> ConicData:
    """The :class:`ConicData` of ``prog``.

    Parameters
    ----------
    prog : pydrake.solvers.MathematicalProgram
    who : str, optional
        The adapter's name, for the error messages.
    infinity : float, optional
        Bounds of at least this magnitude are no constraint.

    Returns
    -------
    ConicData

    Examples
    --------
    >>> import numpy as np
    >>> from pydrake.solvers import MathematicalProgram
    >>> prog = MathematicalProgram()
    >>> x = prog.NewContinuousVariables(2)
    >>> _ = prog.AddLinearCost(np.array([1.0, 0.0]), 0.0, x)
    >>> _ = prog.AddLinearMatrixInequalityConstraint(
    ...     [np.zeros((2, 2)), np.eye(2), np.array([[0., 1], [1, 0]])], x)
    >>> d = read_program(prog)
    >>> d.blocks[0].m, d.blocks[0].C.toarray().tolist()
    (2, [[1.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
    """
    n = prog.num_vars()
    for binding in prog.GetAllConstraints():
        ev = binding.evaluator()
        if not isinstance(ev, (LinearConstraint,
                               LinearMatrixInequalityConstraint,
                               PositiveSemidefiniteConstraint)):
            raise UnsupportedProgramError(
                f"{who} does not support {type(ev).__name__} ({binding}); "
                f"supported: {SUPPORTED}")
    q = np.zeros(n)
    const = 0.0
    for cost in prog.GetAllCosts():
        cev = cost.evaluator()
        if type(cev).__name__ != "LinearCost":
            raise UnsupportedProgramError(
                f"{who} does not support {type(cev).__name__} ({cost}); "
                "supported costs: LinearCost")
        lin = cast(LinearCost, cev)  # (its type, just above)
        a = np.asarray(lin.a(), dtype=float)
        check_finite(f"linear cost {cost}", a, [lin.b()])
        np.add.at(q, prog.FindDecisionVariableIndices(cost.variables()),
                  a)
        const += float(lin.b())
    eq, ineq = _Rows(), _Rows()
    for binding in prog.GetAllConstraints():
        if isinstance(binding.evaluator(), LinearConstraint):
            _linear_rows(prog, eq, ineq, binding, infinity)
    blocks = []
    for lmi in prog.linear_matrix_inequality_constraints():
        F = [np.asarray(f, dtype=float) for f in lmi.evaluator().F()]
        F0 = F[0]
        Fk = np.array(F[1:]).reshape(len(F) - 1, *F0.shape)
        check_finite("a linear matrix inequality", F0, Fk)
        cols = prog.FindDecisionVariableIndices(lmi.variables())
        if F0.shape[0] == 1:
            # A 1 x 1 LMI is a linear inequality F0 + f^T x >= 0.
            ineq.add(-Fk[:, 0, 0].reshape(1, -1), F0[0, 0], cols)
            continue
        blocks.append(_lmi_block(F0, Fk, cols, n))
    for psd in prog.positive_semidefinite_constraints():
        m = psd.evaluator().matrix_rows()
        idx = np.asarray(prog.FindDecisionVariableIndices(
            psd.variables())).reshape(m, m, order="F")
        blocks.append(_psd_block(idx, n))
    A_eq, b_eq = eq.matrix(n)
    G_l, h_l = ineq.matrix(n)
    check_finite("the constraint right-hand side", b_eq, h_l)
    return ConicData(n, q, const, A_eq, b_eq, G_l, h_l, blocks)
