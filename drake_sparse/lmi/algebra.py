"""Matrix algebra of the LMI synthesis: affine matrix functions of the
decision vector, symmetric block assembly and the vertex form's variable
layout.

Every LMI of :mod:`drake_sparse.lmi.synthesis` is an affine function
``M(v) = M0 + sum_k v[k] M_k`` of one decision vector ``v``; :class:`Affine`
stores ``M0`` and the stack of ``M_k`` densely, so an LMI is posed in
MathematicalProgram from its coefficient matrices and checked at a point
with one ``tensordot``.
"""

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike


class Affine:
    """``const + sum_k v[k] coef[k]`` for the decision vector ``v``."""

    __slots__ = ("const", "coef")

    def __init__(self, const: np.ndarray, coef: np.ndarray) -> None:
        self.const = const
        self.coef = coef

    @classmethod
    def constant(cls, M: ArrayLike, n: int) -> "Affine":
        M = np.asarray(M, dtype=float)
        return cls(M, np.zeros((n,) + M.shape))

    @property
    def shape(self) -> tuple[int, ...]:
        return self.const.shape

    def __add__(self, other: "Affine") -> "Affine":
        return Affine(self.const + other.const, self.coef + other.coef)

    def __neg__(self) -> "Affine":
        return Affine(-self.const, -self.coef)

    @property
    def T(self) -> "Affine":
        return Affine(self.const.T, self.coef.transpose(0, 2, 1))

    def lmul(self, M: np.ndarray) -> "Affine":
        """``M @ self``."""
        return Affine(M @ self.const, np.matmul(M, self.coef))

    def rmul(self, M: np.ndarray) -> "Affine":
        """``self @ M``."""
        return Affine(self.const @ M, np.matmul(self.coef, M))

    def he(self) -> "Affine":
        """``He(self) = self + self^T``."""
        return self + self.T


def take_rows(M: Affine, idx: np.ndarray) -> Affine:
    """Rows ``idx`` of an Affine."""
    return Affine(M.const[idx], M.coef[:, idx])


def submatrix(M: Affine, rows: np.ndarray, cols: np.ndarray) -> Affine:
    """The sub-block ``M[rows][:, cols]`` of an Affine."""
    return Affine(M.const[np.ix_(rows, cols)], M.coef[:, rows][:, :, cols])


def block_matrix(rows: Sequence[Sequence[Affine | None]],
                 n: int) -> Affine:
    """Assembles a symmetric block matrix of Affine (None = zero block).

    Only the blocks on and below the diagonal are read; the upper ones are
    their transposes.
    """
    sizes = []
    for i in range(len(rows)):
        diagonal = rows[i][i]
        assert diagonal is not None, "a diagonal block is never zero"
        sizes.append(diagonal.shape[0])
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
    return Affine(const, coef)


class LayoutOps:
    """What every decision-vector layout offers on top of its own slices
    (it sets ``n``, the length of ``v``, ``sz``, ``iuz`` for ``Z``,
    ``sgam`` for the gamma_i and ``ig`` for gamma0); shared by the vertex
    and the multiplier layouts."""

    n: int
    ns: int
    sz: slice
    iuz: tuple[np.ndarray, np.ndarray]
    sgam: slice
    ig: int | None

    def scalar(self, index: int, coefficient: float = 1.0) -> Affine:
        """``coefficient * v[index]`` as a 1 x 1 Affine."""
        coef = np.zeros((self.n, 1, 1))
        coef[index, 0, 0] = coefficient
        return Affine(np.zeros((1, 1)), coef)

    def scaled_identity(self, index: int | None, size: int,
                        coefficient: float) -> Affine:
        """``coefficient * v[index] * I`` of the given size."""
        coef = np.zeros((self.n, size, size))
        coef[index] = coefficient * np.eye(size)
        return Affine(np.zeros((size, size)), coef)

    def z_diagonal(self) -> np.ndarray:
        """Indices in v of the diagonal entries of Z."""
        diag = self.iuz[0] == self.iuz[1]
        return np.arange(self.sz.start, self.sz.stop)[diag]

    def objective(
        self, *, norm: str, gamma0: float, alpha: np.ndarray,
        selected: Sequence[int], minimise_gamma0: bool,
    ) -> tuple[np.ndarray, list[tuple[str, np.ndarray, float]]]:
        """The cost vector and the linear ``tr(Z) < gamma0^2`` (H2).

        Returns ``(cost, linear)``: ``cost . v`` is ``sum_i alpha_i
        gamma_i`` (weights normalised to max 1, an exact rescaling), or
        ``gamma0`` (H-infinity) or ``tr(Z)`` (H2) when minimising gamma0;
        ``linear`` is the list of ``(name, row, bound)`` to impose.
        """
        cost = np.zeros(self.n)
        linear = []
        if minimise_gamma0:
            if norm == "hinf":
                cost[self.ig] = 1.0
            else:
                cost[self.z_diagonal()] = 1.0  # tr(Z)
        elif selected:
            cost[self.sgam] = alpha / np.max(alpha)
        if norm == "h2" and not minimise_gamma0:
            # Theorem 2: tr(Z) < gamma0^2.
            row = np.zeros(self.n)
            row[self.z_diagonal()] = 1.0
            linear.append(("tr(Z) < gamma0^2", row, gamma0**2))
        return cost, linear


class Layout(LayoutOps):
    """Index layout of the decision vector ``v = [x; w; gamma; z; h; g]``.

    ``x`` holds the upper triangle of ``X`` (row-major), ``w`` the entries
    ``W_j[a, c]`` for ``j`` in ``0..pw``, selected actuator ``a``, column
    ``c``; ``gamma`` one bound per selected actuator; ``z`` the upper
    triangle of ``Z`` (H2); ``h`` the upper triangles of the per-actuator
    Gram bounds ``G_a`` (scheduled W only, see ``_build``); ``g`` is
    ``gamma0`` itself (minimum-gamma0 H-infinity problems only).
    """

    def __init__(self, *, nx: int, nu: int, nz: int, selected: Sequence[int],
                 pw: int, with_z: bool, with_g: bool, gram: bool) -> None:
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
        self.EX = sym_basis(nx)
        self.EZ = sym_basis(nz) if with_z else None
        self.EG = sym_basis(pw + 1) if gram else None

    def X(self) -> Affine:
        """X as an Affine of v."""
        coef = np.zeros((self.n, self.nx, self.nx))
        coef[self.sx] = self.EX
        return Affine(np.zeros((self.nx, self.nx)), coef)

    def Z(self) -> Affine:
        coef = np.zeros((self.n, self.nz, self.nz))
        coef[self.sz] = self.EZ
        return Affine(np.zeros((self.nz, self.nz)), coef)

    def W(self, r: ArrayLike) -> Affine:
        """W(rho) (``nu x nx``, zero rows for unselected actuators)."""
        w = np.concatenate([[1.0], np.asarray(r, dtype=float)[: self.pw]])
        coef = np.zeros((self.n, self.nu, self.nx))
        blk = coef[self.sw].reshape(1 + self.pw, self.ns, self.nx,
                                    self.nu, self.nx)
        for j in range(1 + self.pw):
            for s, a in enumerate(self.selected):
                blk[j, s, :, a, :] = w[j] * np.eye(self.nx)
        return Affine(np.zeros((self.nu, self.nx)), coef)

    def row_W(self, r: ArrayLike, s: int) -> Affine:
        """row_s(W(rho)) of the s-th selected actuator (``1 x nx``)."""
        w = np.concatenate([[1.0], np.asarray(r, dtype=float)[: self.pw]])
        return self.W_rows(s).lmul(w.reshape(1, -1))

    def W_rows(self, s: int) -> Affine:
        """``[w_0; w_1; ...; w_pw]`` of the s-th selected actuator: row s of
        ``W_0, W_1, ...`` stacked, ``(1 + pw) x nx``."""
        coef = np.zeros((self.n, 1 + self.pw, self.nx))
        blk = coef[self.sw].reshape(1 + self.pw, self.ns, self.nx,
                                    1 + self.pw, self.nx)
        for j in range(1 + self.pw):
            blk[j, s, :, j, :] = np.eye(self.nx)
        return Affine(np.zeros((1 + self.pw, self.nx)), coef)

    def G(self, s: int) -> Affine:
        """The Gram bound ``G_s`` (``(1 + pw) x (1 + pw)``)."""
        m = 1 + self.pw
        coef = np.zeros((self.n, m, m))
        start = self.sh.start + s * self.ng
        coef[start:start + self.ng] = self.EG
        return Affine(np.zeros((m, m)), coef)

    def unpack(
        self, v: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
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


def sym_basis(n: int) -> np.ndarray:
    iu = np.triu_indices(n)
    E = np.zeros((len(iu[0]), n, n))
    k = np.arange(len(iu[0]))
    E[k, iu[0], iu[1]] = 1.0
    E[k, iu[1], iu[0]] = 1.0
    return E

