"""The decision vector and the parameter terms of the multiplier LMIs.

:class:`_MultiplierLayout` places ``X``, ``W_c``, the ``V_j``, the
``gamma_i``, ``Z`` and the multipliers ``S`` in one decision vector and
builds each as an affine function of it (:mod:`drake_sparse.lmi_algebra`);
:class:`_Terms` gives, for one parameter and one LMI, the constant and
variable factors ``C_j``, ``Y_j`` of its term ``He(C_j Y_j^T)`` (see
:mod:`drake_sparse.multiplier_lmis` for the derivation).
"""

import numpy as np

from drake_sparse.lmi_algebra import _Affine, _LayoutOps, _sym_basis

__all__: list[str] = []


class _MultiplierLayout(_LayoutOps):
    """The decision vector ``v = [x; w_c; v_1..v_p; gamma; z; g; S...]``.

    ``x``: upper triangle of ``X``; ``w_c``: ``W_c`` of the selected rows;
    ``v_j``: ``V_j`` of the selected rows (scheduled only); ``gamma`` one
    per selected actuator; ``z`` the upper triangle of ``Z`` (H2); ``g`` is
    ``gamma0`` (minimum-gamma0 H-infinity); then the symmetric multipliers,
    allocated by :meth:`new_sym`.
    """

    def __init__(self, *, nx, nu, nz, selected, ranks, scheduled, with_z,
                 with_g, center, Rx):
        self.nx, self.nu, self.nz = nx, nu, nz
        self.selected = list(selected)
        self.ns = ns = len(self.selected)
        self.center = np.asarray(center, float)
        self.Rx = Rx
        self.p = len(ranks)
        n = 0

        def take(k):
            nonlocal n
            s = slice(n, n + k)
            n += k
            return s

        self.sx = take(nx * (nx + 1) // 2)
        self.swc = take(ns * nx)
        # V_j only where it changes W (R_xj != 0).
        self.has_v = [bool(scheduled and r and np.any(Rx[j]))
                      for j, r in enumerate(ranks)]
        self.sv = [take(ns * r) if h else None
                   for r, h in zip(ranks, self.has_v, strict=True)]
        self.ranks = list(ranks)
        self.sgam = take(ns)
        self.sz = take(nz * (nz + 1) // 2 if with_z else 0)
        self.ig = take(1).start if with_g else None
        self.pw = self.p if scheduled else 0
        self.n = n
        self.sym = []  # (key, slice, size) of the multipliers
        self.iu = np.triu_indices(nx)
        self.iuz = np.triu_indices(nz)

    def new_sym(self, key, m):
        s = slice(self.n, self.n + m * (m + 1) // 2)
        self.n = s.stop
        self.sym.append((key, s, m))
        return len(self.sym) - 1

    def _sym_affine(self, s, m):
        coef = np.zeros((self.n, m, m))
        coef[s] = _sym_basis(m)
        return _Affine(np.zeros((m, m)), coef)

    def X(self):
        return self._sym_affine(self.sx, self.nx)

    def Z(self):
        return self._sym_affine(self.sz, self.nz)

    def S(self, k):
        _, s, m = self.sym[k]
        return self._sym_affine(s, m)

    def _rows_affine(self, s, cols, rows):
        """Variables at slice ``s`` laid out as ``ns x cols``, embedded in
        the ``rows`` (selected actuators) of an ``nu x cols`` matrix."""
        coef = np.zeros((self.n, self.nu, cols))
        blk = coef[s].reshape(self.ns, cols, self.nu, cols)
        for k, a in enumerate(rows):
            blk[k, :, a, :] = np.eye(cols)
        return _Affine(np.zeros((self.nu, cols)), coef)

    def Wc(self):
        return self._rows_affine(self.swc, self.nx, self.selected)

    def V(self, j):
        return self._rows_affine(self.sv[j], self.ranks[j], self.selected)

    def _sym(self, v, s, m):
        M = np.zeros((m, m))
        M[np.triu_indices(m)] = v[s]
        return M + np.triu(M, 1).T

    def V_values(self, v):
        """The ``V_j`` (``nu x r_j``; zeros where there is none)."""
        out = []
        for j in range(self.p):
            Vj = np.zeros((self.nu, self.ranks[j]))
            if self.sv[j] is not None:
                Vj[self.selected] = v[self.sv[j]].reshape(self.ns, -1)
            out.append(Vj)
        return out

    def unpack(self, v):
        X = self._sym(v, self.sx, self.nx)
        Wc = np.zeros((self.nu, self.nx))
        Wc[self.selected] = v[self.swc].reshape(self.ns, self.nx)
        W = np.zeros((1 + self.pw, self.nu, self.nx))
        W[0] = Wc
        for j, Vj in enumerate(self.V_values(v)[: self.pw]):
            # W(rho) = W_c + sum_j (rho_j - c_j) V_j R_xj^T.
            W[1 + j] = Vj @ self.Rx[j].T
            W[0] -= self.center[j] * W[1 + j]
        gammas = np.zeros(self.nu)
        gammas[self.selected] = v[self.sgam]
        Z = self._sym(v, self.sz, self.nz) if self.sz.stop > self.sz.start \
            else None
        return X, W, gammas, Z

    def multipliers(self, v):
        """``{key: S}`` of every multiplier at ``v``."""
        return {key: self._sym(v, s, m) for key, s, m in self.sym}


def _vstack(parts, n):
    """Stacks _Affine blocks (or constant arrays) vertically."""
    parts = [q if isinstance(q, _Affine) else _Affine.constant(q, n)
             for q in parts]
    return _Affine(np.concatenate([q.const for q in parts], axis=0),
                   np.concatenate([q.coef for q in parts], axis=1))


def _hstack(parts):
    return _Affine(np.concatenate([q.const for q in parts], axis=1),
                   np.concatenate([q.coef for q in parts], axis=2))


class _Terms:
    """The factors of parameter j's term in an LMI with the given rows.

    Row blocks and their parts of the plant factors ``P`` (constant), ``Q``
    (variable) and the controller factors ``Q'`` (constant), ``P'``
    (variable), so that the term is ``He(P Q^T) + He(P' Q'^T)``:

    ======  =======  ==========  ==========  ============
    row     P        Q           Q'          P'
    ======  =======  ==========  ==========  ============
    ``x``   ``L_x``  ``X R_x``   ``R_x``     ``Bu V``
    ``w``   0        ``R_w``     0           0
    ``z``   ``L_z``  0           0           ``Du V``
    ``xr``  0        ``X R_x``   ``R_x``     0
    ``g``   0        0           0           ``row_a(V)``
    ======  =======  ==========  ==========  ============

    (``xr`` is the ``-X`` side of Theorem 2's output LMI and of the
    per-actuator blocks, ``g`` their scalar row.) A term whose constant
    or variable factor is structurally zero is left out.
    """

    def __init__(self, model, factors, lay, j, rows, actuator=None):
        self.model, self.lay, self.j, self.rows = model, lay, j, rows
        self.actuator = actuator
        nx = model.nx
        f = factors[j]
        self.Lx, self.Lz = f.L[:nx], f.L[nx:]
        self.Rx, self.Rw = f.R[:nx], f.R[nx:]
        self.r = f.rank
        sizes = dict(x=nx, w=model.nw, z=model.nz, xr=nx, g=1)
        self.sizes = [sizes[k] for k in rows]
        P = self._const("P")
        q_nonzero = any((k in ("x", "xr") and np.any(self.Rx))
                        or (k == "w" and np.any(self.Rw)) for k in rows)
        self.plant = self.r > 0 and bool(np.any(P)) and q_nonzero
        bu, du = model.Bu[0], model.Du[0]
        p_nonzero = any((k == "x" and np.any(bu)) or (k == "z" and np.any(du))
                        or k == "g" for k in rows)
        self.controller = lay.has_v[j] and p_nonzero
        self.kinds = ([["plant"]] if self.plant else []) + (
            [["controller"]] if self.controller else [])
        self.width = self.r * (self.plant + self.controller)

    def _const(self, which):
        parts = []
        for k, m in zip(self.rows, self.sizes, strict=True):
            blk = np.zeros((m, self.r))
            if which == "P" and k == "x":
                blk = self.Lx
            elif which == "P" and k == "z":
                blk = self.Lz
            elif which == "Q'" and k in ("x", "xr"):
                blk = self.Rx
            parts.append(blk)
        return np.concatenate(parts, axis=0)

    def _var(self, which, X, V):
        n = self.lay.n
        parts = []
        for k, m in zip(self.rows, self.sizes, strict=True):
            if which == "Q" and k in ("x", "xr"):
                parts.append(X.rmul(self.Rx))
            elif which == "Q" and k == "w":
                parts.append(self.Rw)
            elif which == "P'" and k == "x":
                parts.append(V.lmul(self.model.Bu[0]))
            elif which == "P'" and k == "z":
                parts.append(V.lmul(self.model.Du[0]))
            elif which == "P'" and k == "g":
                parts.append(_Affine(V.const[[self.actuator]],
                                     V.coef[:, [self.actuator]]))
            else:
                parts.append(np.zeros((m, self.r)))
        return _vstack(parts, n)

    def factors(self, X):
        """``(C, Y)``: the constant ``[P, Q']`` and variable ``[Q, P']``
        of the kept terms."""
        C, Y = [], []
        V = self.lay.V(self.j) if self.controller else None
        if self.plant:
            C.append(self._const("P"))
            Y.append(self._var("Q", X, V))
        if self.controller:
            C.append(self._const("Q'"))
            Y.append(self._var("P'", X, V))
        return np.concatenate(C, axis=1), _hstack(Y)
