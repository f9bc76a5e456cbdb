"""The solve step of one factorisation of ``cvxopt_kkt.SparseLmiKkt``.

``SparseLmiKkt(W)`` factors the KKT system of one interior-point iteration
and returns one of these: :class:`Solve` by the Cholesky factor of the
formed Schur complement, refined on the exact operator, or
:class:`QrSolve` by the QR factors of the scaled ``W^-T G`` (the
endgame, where the normal equations have lost too many digits). Each is
the ``f(x, y, z)`` CVXOPT's ``conelp`` calls: it overwrites ``x, y, z``
with ``ux, uy, W uz``.
"""

from collections.abc import Sequence
from typing import Any, Self

import numpy as np
import scipy.linalg as sla
import scipy.linalg.lapack as lapack
from numpy.typing import ArrayLike

from drake_sparse.solvers.kkt.compress import pack_sym, unpack_sym
from drake_sparse.solvers.kkt.stacked_qr import StackedQr

# A Cholesky factor as scipy.linalg.cho_factor returns it: (c, lower).
_Cholesky = tuple[np.ndarray, bool]

# Refinement of each solve on the exact operator: at most this many steps,
# until the residual is below this fraction of the right-hand side.
_REFINE_STEPS = 20
_REFINE_TOL = 1e-13


class Solve:
    """``f(x, y, z)`` of one factorisation (see :class:`SparseLmiKkt`)."""

    def __init__(
        self,
        kkt: Any,
        di: np.ndarray,
        R: Sequence[np.ndarray],
        L: _Cholesky,
        K: _Cholesky | None,
        plus_ata: bool,
    ) -> None:
        # kkt: the SparseLmiKkt (its module imports this one).
        self.kkt, self.di, self.R = kkt, di, R
        self.L, self.K, self.plus_ata = L, K, plus_ata
        # Runs of consecutive blocks of one size (the vertex form's blocks
        # of one LMI), their scalings stacked: one batched product a run
        # instead of one a block (37 blocks on the 5-bar wing).
        self.runs: list[tuple[int, int, int, np.ndarray, np.ndarray,
                              np.ndarray]] = []
        sizes, off = kkt.sizes, kkt.offsets
        t0 = 0
        while t0 < len(sizes):
            t1 = t0
            while t1 < len(sizes) and sizes[t1] == sizes[t0]:
                t1 += 1
            Rs = np.stack(R[t0:t1])
            self.runs.append((sizes[t0], off[t0], off[t1], Rs,
                              Rs.transpose(0, 2, 1), Rs @ Rs.transpose(
                                  0, 2, 1)))
            t0 = t1

    def _blocks(self, v, kind):
        """Every block's ``Z`` of the 's' part ``v`` (length sum m^2,
        column-major blocks) mapped to ``R^T sym(Z) R`` (``kind`` "wt":
        ``W^-T``; ``sym`` of CVXOPT's lower-triangle storage), ``R^T Z R``
        ("rt"), ``R Z R^T`` ("r") or ``S Z S`` ("s", ``S = R R^T``), the
        results vec'd into one vector."""
        out = np.empty_like(v)
        for m, lo, hi, Rs, RTs, Ss in self.runs:
            # Column-major m x m blocks: the C-order reshape is Z^T.
            Z = v[lo:hi].reshape(-1, m, m).transpose(0, 2, 1)
            if kind == "wt":
                low, strict = _masks(m)
                Z = Z * low + (Z * strict).transpose(0, 2, 1)
                M = RTs @ Z @ Rs
            elif kind == "rt":
                M = RTs @ Z @ Rs
            elif kind == "r":
                M = Rs @ Z @ RTs
            else:
                M = Ss @ Z @ Ss
            out[lo:hi] = M.transpose(0, 2, 1).reshape(-1)
        return out

    def __call__(self, x, y, z):
        k = self.kkt
        bx = np.array(x).ravel()
        by = np.array(y).ravel()
        bz = np.array(z).ravel()
        ml = k.ml
        # u = W^-T bz, v = W^-1 u; rhs = bx + G^T v.
        u_l = self.di * bz[:ml]
        U = self._blocks(bz[ml:], "wt")
        V = self._blocks(U, "r")
        rhs = bx + k.G_lT @ (self.di * u_l) + k.G_ST @ V
        ux, uy = self._reduced(rhs, by)
        if uy is not None:
            y[:] = _cvx(uy)
        # W uz = W^-T (G ux - bz) = W^-T G ux - u.
        out = np.empty_like(bz)
        out[:ml] = self.di * (k.G_l @ ux) - u_l
        out[ml:] = self._blocks(k.G_S @ ux, "rt") - U
        x[:] = _cvx(ux)
        z[:] = _cvx(out)

    def _exact(self, u):
        """``H u`` by the blocks' scalings, without the formed ``H``."""
        k = self.kkt
        out = k.G_lT @ (self.di ** 2 * (k.G_l @ u))
        return out + k.G_ST @ self._blocks(k.G_S @ u, "s")

    def _direct(self, r, by):
        """The solution by the factors of the formed ``H``."""
        k = self.kkt
        if not k.A.shape[0]:
            return sla.cho_solve(self.L, r, check_finite=False), None
        if self.plus_ata:
            r = r + k.A_T @ by
        w = sla.cho_solve(self.L, r, check_finite=False)
        uy = sla.cho_solve(self.K, k.A @ w - by, check_finite=False)
        return sla.cho_solve(self.L, r - k.A_T @ uy, check_finite=False), uy

    def _reduced(self, r, by):
        """``H ux + A^T uy = r``, ``A ux = by``, refined on the exact ``H``.

        ``H`` formed from ``S = R R^T`` loses accuracy as the scalings
        grow ill-conditioned near the optimum (the residual of the
        formed-``H`` solution reached 1e-5 of the right-hand side on the
        8-bar wing's multiplier program and stalled CVXOPT's dual
        residual at 5e-7): as in SDPT3, the solve is refined against the
        exact operator: preconditioned conjugate gradients with the
        Cholesky factor as the preconditioner (iterative refinement when
        there are equality constraints).
        """
        k = self.kkt
        ux, uy = self._direct(r, by)
        rn = float(np.linalg.norm(r)) + float(np.linalg.norm(by))
        if rn == 0.0:
            return ux, uy
        tol = _REFINE_TOL * rn
        if uy is not None:
            for _ in range(_REFINE_STEPS):
                r1 = r - self._exact(ux) - k.A_T @ uy
                r2 = by - k.A @ ux
                if np.linalg.norm(r1) + np.linalg.norm(r2) <= tol:
                    break
                dx, dy = self._direct(r1, r2)
                ux, uy = ux + dx, uy + dy
            return ux, uy
        res = r - self._exact(ux)
        zr = self._direct(res, by)[0]
        d = zr.copy()
        rz = float(res @ zr)
        for _ in range(_REFINE_STEPS):
            if np.linalg.norm(res) <= tol or rz <= 0.0:
                break
            Hd = self._exact(d)
            dHd = float(d @ Hd)
            if not dHd > 0.0:
                break
            step = rz / dHd
            ux = ux + step * d
            res = res - step * Hd
            zr = self._direct(res, by)[0]
            rz, rz_old = float(res @ zr), rz
            d = zr + (rz / rz_old) * d
        self.kkt.refine_norm = max(self.kkt.refine_norm,
                                   float(np.linalg.norm(res)) / rn)
        return ux, None


class Reflectors:
    """``Q`` of a tall ``Y = Q R`` (``r x n``, ``r > n``) in LAPACK's
    Householder form (``dgeqrf``), applied by ``dormqr`` without forming
    it (``dorgqr`` would cost as much as the factorisation again).

    Examples
    --------
    >>> import numpy as np
    >>> Y = np.array([[3.0, 1.0], [4.0, 2.0], [0.0, 2.0]])
    >>> q = Reflectors.factor(Y)
    >>> R = np.triu(q.qr[:2])
    >>> bool(np.allclose(q.apply(R @ np.array([1.0, -1.0])),
    ...                  Y @ np.array([1.0, -1.0])))
    True
    >>> bool(np.allclose(q.t_apply(Y[:, 1]), R[:, 1]))
    True
    """

    def __init__(self, qr: np.ndarray, tau: np.ndarray) -> None:
        self.qr, self.tau = qr, tau
        self.ncols = qr.shape[1]

    @classmethod
    def factor(cls, Y: np.ndarray) -> Self:
        """The reflectors of ``Y`` (copied; ``ArithmeticError`` when
        LAPACK fails)."""
        if Y.shape[1] == 0:
            # No columns (a block without variables): Q^T u is empty.
            return cls(np.zeros(Y.shape), np.zeros(0))
        qr, tau, _, info = lapack.dgeqrf(np.asfortranarray(Y),
                                         lwork=64 * Y.shape[1])
        if info != 0:
            raise ArithmeticError(f"LAPACK dgeqrf failed ({info})")
        return cls(qr, tau)

    def _ormqr(self, c, trans):
        if self.ncols == 0:
            return np.zeros(c.size)
        cq, _, info = lapack.dormqr("L", "T" if trans else "N", self.qr,
                                    self.tau, c[:, None], lwork=64)
        if info != 0:
            raise ArithmeticError(f"LAPACK dormqr failed ({info})")
        return cq.ravel()

    def t_apply(self, u: ArrayLike) -> np.ndarray:
        """``Q^T u`` (the first ``n`` entries: thin ``Q``)."""
        return self._ormqr(np.array(u, dtype=float), True)[:self.ncols]

    def apply(self, v: ArrayLike) -> np.ndarray:
        """``Q v`` (thin ``Q``: ``v`` of length ``n``)."""
        c = np.zeros(self.qr.shape[0])
        c[:self.ncols] = v
        return self._ormqr(c, False)


class QrSolve(Solve):
    """``f(x, y, z)`` from ``W^-T G = Q R_Y`` (CVXOPT's ``kkt_qr``
    approach): with ``u = W^-T bz``, ``ux = R_Y^-1 (R_Y^-T (bx - A^T uy)
    + Q^T u)`` and ``W uz = Q (R_Y^-T (bx - A^T uy) + Q^T u) - u``, ``uy``
    from ``K uy = A H^-1 (bx + R_Y^T Q^T u) - by``."""

    def __init__(
        self,
        kkt: Any,
        di: np.ndarray,
        R: Sequence[np.ndarray],
        L: _Cholesky,
        K: _Cholesky | None,
        plus_ata: bool,
        Q: StackedQr,
        Qb: Sequence[Reflectors | None],
    ) -> None:
        super().__init__(kkt, di, R, L, K, plus_ata)
        self.Q, self.Qb = Q, Qb

    def _apply(self, v, trans):
        """``Q^T v`` (``trans``; the first ``n`` entries) or ``Q v``
        (``v`` of length ``n``); ``Q`` has ``t_apply`` and ``apply``
        (:class:`drake_sparse.solvers.kkt.stacked_qr.StackedQr`, which
        ``SparseLmiKkt._factor_qr`` makes)."""
        return self.Q.t_apply(v) if trans else self.Q.apply(v)

    def __call__(self, x, y, z):
        k = self.kkt
        bx = np.array(x).ravel()
        by = np.array(y).ravel()
        bz = np.array(z).ravel()
        ml = k.ml
        # u = W^-T bz in the rows of Y (ubs: each block's, packed).
        Wz = self._blocks(bz[ml:], "wt")
        ubs = [pack_sym(Wz[lo:hi].reshape(m, m, order="F"))
               for m, lo, hi in zip(k.sizes, k.offsets[:-1], k.offsets[1:],
                                    strict=True)]
        parts = [self.di * bz[:ml]]
        for t, u in enumerate(ubs):
            parts.append(u if self.Qb[t] is None else self.Qb[t].t_apply(
                u))
        u = np.concatenate(parts)
        Lf = self.L[0]
        qu = self._apply(u, True)
        # H = R_Y^T R_Y = Lf Lf^T.
        v = sla.solve_triangular(Lf, bx, lower=True, check_finite=False)
        if k.A.shape[0]:
            w = sla.solve_triangular(Lf.T, v + qu, lower=False,
                                     check_finite=False)
            uy = sla.cho_solve(self.K, k.A @ w - by, check_finite=False)
            v = sla.solve_triangular(Lf, bx - k.A_T @ uy, lower=True,
                                     check_finite=False)
            y[:] = _cvx(uy)
        v += qu
        ux = sla.solve_triangular(Lf.T, v, lower=False, check_finite=False)
        wz = self._apply(v, False) - u
        out = np.empty_like(bz)
        out[:ml] = wz[:ml]
        # The blocks' parts of Q v - u, back from Y's rows to full
        # matrices: the per-block reduction keeps only Q_b's range, and
        # (I - Q_b Q_b^T) u_b is the rest of -u_b.
        off = ml
        for t, m in enumerate(k.sizes):
            lo, hi = k.offsets[t], k.offsets[t + 1]
            ub = ubs[t]
            q = self.Qb[t]
            r = ub.size if q is None else q.ncols
            seg = wz[off:off + r]
            off += r
            full = seg if q is None else q.apply(seg + q.t_apply(ub)) - ub
            out[ml + lo:ml + hi] = unpack_sym(full, m).ravel(order="F")
        x[:] = _cvx(ux)
        z[:] = _cvx(out)


_TRI: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def _masks(m):
    """``np.tri(m)`` and its strict part, made once a size."""
    if m not in _TRI:
        _TRI[m] = (np.tri(m), np.tri(m, k=-1))
    return _TRI[m]


def _cvx(a):
    from cvxopt import matrix

    return matrix(np.ascontiguousarray(a, dtype=float).reshape(-1, 1))
