"""The multiplier formulation: polynomial in the number of parameters p.

The vertex form (:mod:`drake_sparse.lmi.vertex`) imposes every LMI at the
``2**p`` corners of the box. Here each LMI is imposed on the whole box by
one LMI whose size grows linearly with ``p``, for models whose parameter
dependence has low rank.

Factored parameter dependence. With ``Bu`` and ``Du`` constant, each
parameter's coefficient is factored (SVD, :func:`parameter_factors`, or
given by the user)::

    [[A_j, Bw_j], [Cz_j, Dw_j]] = L_j R_j^T,   L_j = [L_xj; L_zj],
                                                R_j = [R_xj; R_wj],

of rank ``r_j`` (on the wing ``A_j = [[0, 0], [-k2 M0^-1 e_j e_j^T, 0]]``
has rank 1). The box ``rho_j = c_j + d_j theta_j``, ``|theta_j| <= 1``, is
centred: the nominal data are the model at ``c``.

Controller. ``W(rho) = W_c + sum_j (rho_j - c_j) V_j R_xj^T`` with ``V_j``
(``nu x r_j``) a variable, so ``K(rho) = W(rho) X^-1`` has a rank ``<= r_j``
term per parameter (the vertex form allows a full ``W_j``: that is the
price in conservatism, measured in docs/performance.md, "Formulations");
``scheduled=False`` drops the ``V_j``. ``X`` stays one constant Lyapunov
matrix.

The bound. Every LMI of Theorems 1 and 2 has the form
``M_c + sum_j d_j theta_j He(C_j Y_j^T) < 0`` where ``C_j`` is constant and
``Y_j`` affine in the variables: the plant term ``He(P_j Q_j^T)`` has the
constant ``P_j`` (built from ``L_j``) and the variable ``Q_j`` (``X R_xj``,
and ``R_wj``), the controller term ``He(P'_j Q'_j^T)`` the variable
``P'_j`` (``Bu V_j``, ``Du V_j``) and the constant ``Q'_j`` (``R_xj``), so
``C_j = [P_j, Q'_j]``, ``Y_j = [Q_j, P'_j]``. For any ``S_j > 0`` and
``|theta| <= 1`` (Young's inequality, the scalar D-scaling bound:
``0 <= (theta C S^1/2 - Y S^-1/2)(...)^T``)::

    theta He(C Y^T) <= C S C^T + Y S^-1 Y^T,

so, with a Schur complement on the variable factor (``S^-1`` next to ``Y``
keeps everything linear), the box LMI holds if::

    [[M_c + sum_j d_j C_j S_j C_j^T, sqrt(d_1) Y_1, ..., sqrt(d_p) Y_p],
     [*, -S_1, 0, ...], ..., [*, ..., -S_p]] < 0.

``S_j`` (``2 r_j x 2 r_j``, symmetric) is a full block coupling the plant
and controller terms of parameter ``j``; the block-diagonal choice
``blkdiag(Lam_j, M_j)`` is a special case, so this is never more
conservative than bounding the two terms separately. For one rank-1 term
this is Petersen's lemma (the S-lemma), lossless; in general the bound is
sufficient only. It is applied to:

- the bounded-real LMI of Theorem 1 (rows ``[x; z]`` with the ``w`` block
  Schur-eliminated when ``Bw``, ``Dw`` are constant, else ``[x; w; z]``),
- the Gramian bound ``He(A X + Bu W) + Bw Bw^T < 0`` (rows ``[x]``, or its
  Schur form ``[x; w]`` when ``Bw`` varies),
- Theorem 2's output LMI ``[[-Z, Cz X + Du W], [*, -X]] < 0`` (rows
  ``[z; x]``; the trace bound ``tr Z < gamma0^2`` is parameter-free),
- each selected actuator's ``[[-gamma_a, row_a(W(rho))], [*, -X]] < 0``:
  there only the controller term ``He([row_a(V_j); 0] [0; R_xj]^T)`` varies,
  bounded with ``N_aj`` (``r_j x r_j``): ``[[-gamma_a, row_a(W_c),
  sqrt(d_j) row_a(V_j) ...], [*, -X + sum_j d_j R_xj N_aj R_xj^T, 0],
  [*, 0, -blkdiag(N_aj)]] < 0``, size ``1 + nx + sum_j r_j``.

On the wing with N bars (``nx = 2N``, ``r_j = 1``) the H-infinity problem
has one LMI of ``nx + nz + 2N`` rows and N of ``1 + nx + N``, against
``2**N`` bounded-real LMIs of the vertex form.

References: C. W. Scherer, "LPV control and full block multipliers",
Automatica 37(3), 2001 (full-block S-procedure); P. Apkarian and P.
Gahinet, "A convex characterization of gain-scheduled H-infinity
controllers", IEEE TAC 40(5), 1995; I. R. Petersen, "A stabilization
algorithm for a class of uncertain linear systems", SCL 8, 1987 (the
quadratic bound); A. Ben-Tal and A. Nemirovski, "On tractable
approximations of uncertain linear matrix inequalities affected by
interval uncertainty", SIAM J. Optim. 12(3), 2002 (matrix cube: the same
per-term bound, exact for rank-1 terms when the terms are constant).
"""

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from drake_sparse.lmi.algebra import Affine, LayoutOps, block_matrix, sym_basis
from drake_sparse.lmi.solve import Lmi, LmiProblem, Reductions, set_margins
from drake_sparse.model.lpv import AffineLpvModel

# The factors live in parameter_factors; formulations and synthesis import
# them from here.
from drake_sparse.model.parameter_factors import (  # noqa: F401
    ParameterFactor,
    check_factors,
    parameter_factors,
    scaled_factors,
)

__all__: list[str] = []


class MultiplierLayout(LayoutOps):
    """The decision vector ``v = [x; w_c; v_1..v_p; gamma; z; g; S...]``.

    ``x``: upper triangle of ``X``; ``w_c``: ``W_c`` of the selected rows;
    ``v_j``: ``V_j`` of the selected rows (scheduled only); ``gamma`` one
    per selected actuator; ``z`` the upper triangle of ``Z`` (H2); ``g`` is
    ``gamma0`` (minimum-gamma0 H-infinity); then the symmetric multipliers,
    allocated by :meth:`new_sym`.
    """

    def __init__(self, *, nx: int, nu: int, nz: int,
                 selected: Sequence[int], ranks: Sequence[int],
                 scheduled: bool, with_z: bool, with_g: bool,
                 center: ArrayLike, Rx: Sequence[np.ndarray]) -> None:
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
        # (key, slice, size) of the multipliers
        self.sym: list[tuple[str, slice, int]] = []
        self.iu = np.triu_indices(nx)
        self.iuz = np.triu_indices(nz)

    def new_sym(self, key: str, m: int) -> int:
        s = slice(self.n, self.n + m * (m + 1) // 2)
        self.n = s.stop
        self.sym.append((key, s, m))
        return len(self.sym) - 1

    def _sym_affine(self, s, m):
        coef = np.zeros((self.n, m, m))
        coef[s] = sym_basis(m)
        return Affine(np.zeros((m, m)), coef)

    def X(self) -> Affine:
        return self._sym_affine(self.sx, self.nx)

    def Z(self) -> Affine:
        return self._sym_affine(self.sz, self.nz)

    def S(self, k: int) -> Affine:
        _, s, m = self.sym[k]
        return self._sym_affine(s, m)

    def _rows_affine(self, s, cols, rows):
        """Variables at slice ``s`` laid out as ``ns x cols``, embedded in
        the ``rows`` (selected actuators) of an ``nu x cols`` matrix."""
        coef = np.zeros((self.n, self.nu, cols))
        blk = coef[s].reshape(self.ns, cols, self.nu, cols)
        for k, a in enumerate(rows):
            blk[k, :, a, :] = np.eye(cols)
        return Affine(np.zeros((self.nu, cols)), coef)

    def Wc(self) -> Affine:
        return self._rows_affine(self.swc, self.nx, self.selected)

    def V(self, j: int) -> Affine:
        return self._rows_affine(self.sv[j], self.ranks[j], self.selected)

    def _sym(self, v, s, m):
        M = np.zeros((m, m))
        M[np.triu_indices(m)] = v[s]
        return M + np.triu(M, 1).T

    def V_values(self, v: np.ndarray) -> list[np.ndarray]:
        """The ``V_j`` (``nu x r_j``; zeros where there is none)."""
        out = []
        for j in range(self.p):
            Vj = np.zeros((self.nu, self.ranks[j]))
            if self.sv[j] is not None:
                Vj[self.selected] = v[self.sv[j]].reshape(self.ns, -1)
            out.append(Vj)
        return out

    def unpack(
        self, v: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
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

    def multipliers(self, v: np.ndarray) -> dict[str, np.ndarray]:
        """``{key: S}`` of every multiplier at ``v``."""
        return {key: self._sym(v, s, m) for key, s, m in self.sym}


def _vstack(parts, n):
    """Stacks Affine blocks (or constant arrays) vertically."""
    parts = [q if isinstance(q, Affine) else Affine.constant(q, n)
             for q in parts]
    return Affine(np.concatenate([q.const for q in parts], axis=0),
                   np.concatenate([q.coef for q in parts], axis=1))


def _hstack(parts):
    return Affine(np.concatenate([q.const for q in parts], axis=1),
                   np.concatenate([q.coef for q in parts], axis=2))


class Terms:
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

    def __init__(self, model: AffineLpvModel,
                 factors: Sequence[ParameterFactor], lay: MultiplierLayout,
                 j: int, rows: Sequence[str],
                 actuator: int | None = None) -> None:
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
                parts.append(Affine(V.const[[self.actuator]],
                                     V.coef[:, [self.actuator]]))
            else:
                parts.append(np.zeros((m, self.r)))
        return _vstack(parts, n)

    def factors(self, X: Affine) -> tuple[np.ndarray, Affine]:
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


_ALL = Reductions()


def _robust_lmi(name, Mc, terms, keys, d, lay, X):
    """``[[Mc + sum_j d_j C_j S_j C_j^T, sqrt(d_j) Y_j ...], [*, -S_j]]``
    over the parameters with a term (``keys[j]`` its multiplier)."""
    n = lay.n
    top = Mc  # built for this LMI alone: updated in place
    side = []
    for t in terms:
        if not t.width:
            continue
        C, Y = t.factors(X)
        k = keys[t.j]
        _, sl, m = lay.sym[k]
        # d_j C S_j C^T, filled in on S_j's few entries only (a dense
        # product over all of v costs seconds at N = 16).
        top.coef[sl] += d[t.j] * np.einsum("ia,kab,jb->kij", C,
                                           sym_basis(m), C)
        side.append((Affine(math.sqrt(d[t.j]) * Y.const,
                             math.sqrt(d[t.j]) * Y.coef), lay.S(k)))
    rows = [[top]]
    for i, (Y, S) in enumerate(side):
        rows.append([Y.T] + [None] * i + [-S])
    return Lmi(name, block_matrix(rows, n), 0.0)


def multiplier_program_size(
    model: AffineLpvModel, *, norm: str, gamma0: float,
    selected: Sequence[int], scheduled: bool,
    factors: Sequence[ParameterFactor] | None = None,
    minimise_gamma0: bool = False, reductions: Reductions = _ALL,
) -> tuple[int, list[tuple[int, int]]]:
    """The size of :func:`build_multiplier_problem`'s program, without
    building it.

    Parameters
    ----------
    model : AffineLpvModel
    norm : {"hinf", "h2"}
    gamma0 : float
    selected : list of int
    scheduled : bool
    factors : list of ParameterFactor, optional
        The model's factors; None counts no parameter terms (no
        multipliers), a lower bound on the size that needs no SVD.
    minimise_gamma0 : bool, optional
    reductions : Reductions, optional

    Returns
    -------
    tuple
        ``(n, blocks)``: the length of the decision vector and a list of
        ``(size, count)`` of its LMIs (as
        :func:`~drake_sparse.lmi.vertex.vertex_program_size`).
    """
    nx, nz, nw = model.nx, model.nz, model.nw
    ns = len(selected)
    red = reductions
    factors = list(factors or [])
    sched = bool(scheduled and model.num_params)
    bu, du = np.any(model.Bu[0]), np.any(model.Du[0])
    has_v = [bool(sched and f.rank and np.any(f.R[:nx])) for f in factors]
    n = (nx * (nx + 1) // 2 + ns * nx
         + sum(ns * f.rank for f, h in zip(factors, has_v, strict=True) if h)
         + ns + (nz * (nz + 1) // 2 if norm == "h2" else 0)
         + int(minimise_gamma0 and norm == "hinf"))
    varies_bw = any(np.any(f.R[nx:]) for f in factors)
    eliminated = (red.eliminate_w and norm == "hinf" and not varies_bw
                  and not minimise_gamma0)
    gramian_implied = red.drop_implied and eliminated and gamma0 <= 1.0
    size = dict(x=nx, w=nw, z=nz, xr=nx, g=1)
    specs = []  # (rows, count, implied), as build_multiplier_problem's
    if norm == "hinf":
        specs.append((["x", "z"] if eliminated else ["x", "w", "z"], 1,
                      False))
    if norm == "h2":
        specs.append((["z", "xr"], 1, False))
    specs.append((["x", "w"] if varies_bw else ["x"], 1, gramian_implied))
    if ns:
        specs.append((["g", "xr"], ns, False))
    blocks = []
    for rows, count, implied in specs:
        widths = []
        for f, h in zip(factors, has_v, strict=True):
            # _Terms' test of a structurally nonzero term, on the factors.
            L, R = f.L, f.R
            plant = f.rank > 0 and (
                ("x" in rows and np.any(L[:nx])) or
                ("z" in rows and np.any(L[nx:]))) and (
                (("x" in rows or "xr" in rows) and np.any(R[:nx])) or
                ("w" in rows and np.any(R[nx:])))
            controller = h and (("x" in rows and bu) or ("z" in rows and du)
                                or "g" in rows)
            widths.append(f.rank * (bool(plant) + bool(controller)))
        base = sum(size[k] for k in rows)
        if implied:
            blocks.append((base, count))
            continue
        n += count * sum(w * (w + 1) // 2 for w in widths)
        blocks.append((base + sum(widths), count))
    if (not selected and norm == "hinf") or not red.drop_implied:
        blocks.append((nx, 1))
    return n, blocks


def build_multiplier_problem(
    model: AffineLpvModel, *, norm: str, gamma0: float, gamma_ub: float,
    alpha: np.ndarray, selected: Sequence[int], scheduled: bool, eps: float,
    factors: Sequence[ParameterFactor], minimise_gamma0: bool = False,
    reductions: Reductions = _ALL,
) -> LmiProblem:
    """Poses Theorem 1 or 2 (or the minimum-gamma0 problem) on the whole
    box with multipliers (see the module docstring).

    ``factors`` are the model's :class:`ParameterFactor` (in the model's
    coordinates, as given). Returns an
    :class:`~drake_sparse.lmi.solve.LmiProblem` whose ``extra`` holds what
    the certificate needs (``"structure"``: the LMIs' rows and terms).
    """
    nx, nu, nz = model.nx, model.nu, model.nz
    red = reductions
    p = model.num_params
    lo, hi = model.rho_lower, model.rho_upper
    center, d = 0.5 * (lo + hi), 0.5 * (hi - lo)
    ranks = [f.rank for f in factors]
    Rx = [f.R[:nx] for f in factors]
    lay = MultiplierLayout(
        nx=nx, nu=nu, nz=nz, selected=selected, ranks=ranks,
        scheduled=bool(scheduled and p), with_z=(norm == "h2"),
        with_g=minimise_gamma0 and norm == "hinf", center=center, Rx=Rx)
    m = model.evaluate(center) if p else model.evaluate(())
    varies_bw = bool(any(np.any(f.R[nx:]) for f in factors))
    eliminated = (red.eliminate_w and norm == "hinf" and not varies_bw
                  and not minimise_gamma0)
    gramian_implied = red.drop_implied and eliminated and gamma0 <= 1.0
    # The robust LMIs: (name, rows, actuator, nominal-matrix builder).
    specs: list[tuple[str, list[str], int | None, str | int]] = []
    if norm == "hinf":
        specs.append(("bounded-real LMI",
                      ["x", "z"] if eliminated else ["x", "w", "z"], None,
                      "brl"))
    if norm == "h2":
        specs.append(("H2 output LMI", ["z", "xr"], None, "h2"))
    specs.append(("Gramian bound", ["x", "w"] if varies_bw else ["x"], None,
                  "gram"))
    for s_, a in enumerate(selected):
        specs.append((f"actuator {a} LMI", ["g", "xr"], a, s_))
    structure: list[dict[str, Any]] = []
    for name, rows, actuator, kind in specs:
        terms = [Terms(model, factors, lay, j, rows, actuator=actuator)
                 for j in range(p)]
        implied = kind == "gram" and gramian_implied
        keys = {t.j: lay.new_sym(f"{name}: S_{t.j}", t.width)
                for t in terms if t.width and not implied}
        structure.append(dict(name=name, rows=rows, actuator=actuator,
                              kind=kind,
                              terms=terms, keys=keys, implied=implied))
    n = lay.n
    X = lay.X()
    Wc = lay.Wc()
    HE = (X.lmul(m.A) + Wc.lmul(m.Bu)).he()
    F = X.lmul(m.Cz) + Wc.lmul(m.Du)
    lmis = []
    for st in structure:
        kind = st["kind"]
        if kind == "brl" and eliminated:
            g = gamma0
            Mc = block_matrix([[HE + Affine.constant(m.Bw @ m.Bw.T / g, n)],
                         [F + Affine.constant(m.Dw @ m.Bw.T / g, n),
                          Affine.constant(-g * np.eye(nz)
                                           + m.Dw @ m.Dw.T / g, n)]], n)
        elif kind == "brl":
            if minimise_gamma0:
                G_w = lay.scaled_identity(lay.ig, model.nw, -1.0)
                G_z = lay.scaled_identity(lay.ig, nz, -1.0)
            else:
                G_w = Affine.constant(-gamma0 * np.eye(model.nw), n)
                G_z = Affine.constant(-gamma0 * np.eye(nz), n)
            Mc = block_matrix([[HE], [Affine.constant(m.Bw.T, n), G_w],
                         [F, Affine.constant(m.Dw, n), G_z]], n)
        elif kind == "h2":
            Mc = block_matrix([[-lay.Z()], [F.T, -X]], n)
        elif kind == "gram":
            if varies_bw:
                Mc = block_matrix([[HE], [Affine.constant(m.Bw.T, n),
                                    Affine.constant(-np.eye(model.nw), n)]],
                            n)
            else:
                Mc = HE + Affine.constant(m.Bw @ m.Bw.T, n)
        else:
            assert isinstance(kind, int)  # the actuator's place in selected
            s_ = kind
            gam = lay.scalar(lay.sgam.start + s_)
            row = Affine(Wc.const[[st["actuator"]]],
                          Wc.coef[:, [st["actuator"]]])
            Mc = block_matrix([[-gam], [row.T, -X]], n)
        if st["implied"]:
            # Implied by the bounded-real LMI on the box (its (1, 1)
            # block, gamma0 <= 1): only checked, at the centre.
            lmis.append(Lmi(st["name"] + " at the centre", Mc, 0.0,
                             imposed=False))
            continue
        lmis.append(_robust_lmi(st["name"] + " on the box", Mc, st["terms"],
                                st["keys"], d, lay, X))
    if (not selected and norm == "hinf") or not red.drop_implied:
        # X > 0 is otherwise implied by the -X blocks.
        lmis.append(Lmi("X > 0", -X, 0.0))
    cost, bounds = lay.objective(norm=norm, gamma0=gamma0, alpha=alpha,
                                 selected=selected,
                                 minimise_gamma0=minimise_gamma0)
    linear = set_margins(lmis, bounds, eps)
    extra = dict(structure=[
        dict(name=st["name"], rows=list(st["rows"]), actuator=st["actuator"],
             implied=st["implied"],
             terms={t.j: [k for k in ("plant", "controller")
                          if getattr(t, k)] for t in st["terms"]
                    if t.j in st["keys"]},
             keys=dict(st["keys"]))
        for st in structure],
        center=center, half_width=d, eliminated=eliminated)
    return LmiProblem(layout=lay, lmis=lmis, linear=linear, cost=cost,
                      gamma_ub=gamma_ub, formulation="multiplier",
                      extra=extra)


def multiplier_data(problem: LmiProblem, v: np.ndarray, t: float,
                    factors: Sequence[ParameterFactor]) -> dict[str, Any]:
    """What the certificate needs, in the model's coordinates.

    ``v`` is the solution of ``problem``, built in the coordinates
    ``x = t x~``; every multiplier scales as ``t^2`` (the congruence
    ``diag(t I_x, I)`` of each LMI maps the factors as ``C -> t C``,
    ``Y -> Y``), ``V_j`` as ``t``.
    """
    lay = problem.layout
    assert isinstance(lay, MultiplierLayout)  # a multiplier-form problem
    S = lay.multipliers(v)
    keyed = [key for key, _, _ in lay.sym]
    lmis = []
    for st in problem.extra["structure"]:
        lmis.append(dict(
            name=st["name"], rows=st["rows"], actuator=st["actuator"],
            implied=st["implied"],
            terms={int(j): kinds for j, kinds in st["terms"].items()},
            S={int(j): t * t * S[keyed[k]] for j, k in st["keys"].items()}))
    _, W, _, _ = lay.unpack(v)
    return dict(
        center=np.array(problem.extra["center"]),
        half_width=np.array(problem.extra["half_width"]),
        L=[np.array(f.L) for f in factors],
        R=[np.array(f.R) for f in factors],
        V=[t * Vj for Vj in lay.V_values(v)],
        W_c=t * (W[0] + np.tensordot(problem.extra["center"][:W.shape[0] - 1],
                                     W[1:], axes=1)),
        eliminated=bool(problem.extra["eliminated"]),
        lmis=lmis,
    )
