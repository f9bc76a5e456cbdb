"""The vertex-generation formulation ("cuts"): the vertex form's answer at
the cost of the vertices that bind.

With a constant ``X`` every LMI of Theorems 1 and 2 is affine in ``rho``,
so its worst case over the box is a vertex (the vertex form,
:mod:`drake_sparse.lmi.vertex`, imposes all ``2**p``). Most vertices never
bind. Here the SDP holds the LMIs at a working set of vertices only
(:class:`WorkingSet`, per LMI: the bounded-real LMI, Theorem 2's output
LMI, the Gramian bound, each actuator's block); an oracle evaluates the
LMIs of the returned point at every vertex, adds the most violated ones
(per LMI and round at least :data:`ADD_PER_ROUND`, up to its working
set's size: :data:`GROWTH`) and the SDP is solved again, until no
vertex violates (the numpy check of :mod:`drake_sparse.lmi.solve`: every
LMI strictly negative definite). The
optimum is then the vertex form's: the relaxation's optimum is feasible
for all vertices.

The oracle (:func:`vertex_violations`) is numeric
(:mod:`drake_sparse.model.box_scan`): each LMI at the point is
``M_lo + sum_j theta_j D_j`` on the vertices, Schur-reduced on its rows
constant over the box, and tested at all ``2**p`` vertices in chunks
(Cholesky over stacked matrices) up to :data:`EXHAUSTIVE_MAX_PARAMS`
parameters; beyond, by branch and bound over the box, which is an exact
proof when it finishes (and says so when it does not: the point is then
not accepted). The per-actuator blocks ``[[-gamma_a, w_a(rho)], [*, -X]]``
are tested as the quadratic forms ``r^T What_a X^-1 What_a^T r <
gamma_a``, ``r = [1; theta]``.

The working set lives across solves: the solves of one design (the
reweighting, the polish, the exact subset search) and the sweep's points
share one per model, norm and controller class (:func:`shared_working_set`,
or pass ``working_set=``), so a later solve starts with the vertices that
bound the earlier ones and usually needs one oracle pass to confirm.

Controller class. ``W(rho) = W_0 + sum_j rho_j W_j``: the vertex form's
full ``W_j`` when the variable count allows
(:data:`FULL_W_MAX_VARIABLES`), else the structured ``W_j = V_j R_xj^T``
of the multiplier form (:mod:`drake_sparse.lmi.multiplier`, ``R_xj`` the
state part of the parameter's right factor, rank 1 per bar on the wing),
``nu x r_j`` variables per parameter. Its conservatism, that of the
restriction alone (the bound here is exact), is measured against the full
``W`` in docs/performance.md ("Scaling").

The reductions are the vertex form's where they keep the LMIs per vertex
(the Schur elimination of the constant ``w`` block, the Gramian bound
implied when ``gamma0 <= 1``, the Gram form of the per-actuator blocks
with one linear inequality per vertex of the working set). In the SDP,
too, the bounded-real LMI's rows that are constant over the box are
Schur-reduced (:data:`REDUCE_ROWS`): one LMI with a variable ``P`` bounds
their Schur complement and each vertex block keeps the varying rows only
(on the wing ``nx`` rows instead of ``nx + nz``), with the vertex form's
margin exactly (:attr:`_Config.brl_rows`).
"""

import hashlib
import logging
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pydrake.solvers import MathematicalProgram, SolverOptions

from drake_sparse.lmi.algebra import (
    Affine,
    LayoutOps,
    block_matrix,
    submatrix,
    sym_basis,
    take_rows,
)
from drake_sparse.lmi.solve import (
    STRICT,
    Attempt,
    Lmi,
    LmiProblem,
    Reductions,
    bound_violations,
    in_coordinates,
    solve_with_retries,
)
from drake_sparse.model.box_scan import (
    QuadraticFamily,
    branch_and_bound,
    reduce_constant_rows,
    scan_quadratic,
    scan_vertices,
    vertex_bits,
)
from drake_sparse.model.lpv import AffineLpvModel
from drake_sparse.model.parameter_factors import parameter_factors
from drake_sparse.solvers.contract import Outcome

__all__ = [
    "ADD_PER_ROUND",
    "EXHAUSTIVE_MAX_PARAMS",
    "FULL_W_MAX_VARIABLES",
    "CutsBuilder",
    "CutsLayout",
    "WorkingSet",
    "controller_class",
    "shared_working_set",
    "solve_cuts",
    "solve_in_rounds",
    "vertex_violations",
]

_log = logging.getLogger(__name__)

#: The oracle enumerates all 2**p vertices up to this many parameters and
#: uses the branch and bound beyond (docs/performance.md, "Scaling", has
#: the measured cost per vertex).
EXHAUSTIVE_MAX_PARAMS = 22

#: The full W_j while X and W have at most this many variables (the wing
#: up to 8 bars: 1,288); the structured W_j = V_j R_xj^T beyond. Past it
#: the Schur complement of the SDP (dense, n x n) dominates every solve.
FULL_W_MAX_VARIABLES = 1500

#: In the Gram form (full W) the per-actuator bounds are linear
#: inequalities, imposed at every vertex up to this many parameters.
GRAM_ALL_VERTICES = 10

#: Violated vertices added per LMI and oracle round (the worst first): at
#: least this many, and up to the LMI's working-set size times
#: :data:`GROWTH` (the set grows geometrically, so a working set of k
#: vertices takes about log2(k) rounds instead of k / 8; the total cost of
#: the rounds' solves stays within a small multiple of the last one's).
ADD_PER_ROUND = 8

#: See :data:`ADD_PER_ROUND`.
GROWTH = 1.0

#: The structured class's per-actuator blocks in the Gram form too (one
#: LMI ``[[-G_a, What_a], [*, -X]] < 0`` of ``1 + p + nx`` rows per
#: actuator and one linear cut ``r^T G_a r <= gamma_a`` per vertex of its
#: working set) while the oracle enumerates the vertices; else (and with
#: False) one Gram LMI over the working set, ``k + nx`` rows.
STRUCTURED_GRAM = False

#: Schur-reduce the bounded-real LMI's rows constant over the box in the
#: SDP too (one P, :attr:`_Config.brl_rows`); False for the full blocks.
REDUCE_ROWS = True

#: Oracle rounds per solve before the point is given up as not certified.
MAX_ROUNDS = 60


def controller_class(model: AffineLpvModel, scheduled: bool) -> str:
    """``"full"`` or ``"structured"`` (``W_j = V_j R_xj^T``) for the model.

    Parameters
    ----------
    model : AffineLpvModel
    scheduled : bool

    Returns
    -------
    str
        ``"full"`` when ``scheduled`` is False, the model is LTI, or
        ``X`` and the full ``W_0..W_p`` have at most
        :data:`FULL_W_MAX_VARIABLES` entries.

    Examples
    --------
    >>> from drake_sparse.wing.lpv import wing_lpv_model
    >>> from drake_sparse.wing.plant import WingParams
    >>> controller_class(wing_lpv_model(WingParams(num_bars=5)), True)
    'full'
    """
    p = model.num_params if scheduled and not model.is_lti else 0
    nx = model.nx
    count = nx * (nx + 1) // 2 + (1 + p) * model.nu * nx
    return "full" if p == 0 or count <= FULL_W_MAX_VARIABLES else "structured"


class WorkingSet:
    """The vertices at which the SDP holds each LMI, kept across solves.

    Vertices are numbered by their bits (bit ``j`` set: ``rho_j`` at its
    upper end; :func:`drake_sparse.model.box_scan.vertex_bits`). Every LMI
    starts with the two extreme corners.

    Parameters
    ----------
    p : int
        The number of parameters.

    Attributes
    ----------
    vertices : dict
        LMI key (``"brl"``, ``"h2"``, ``"gram"``, ``"act 3"``) -> set of
        vertex numbers.
    rounds, scans : int
        Oracle rounds and scans so far (all solves).
    oracle_time : float
        Seconds spent in the oracle (all solves).

    Examples
    --------
    >>> ws = WorkingSet(3)
    >>> ws.of("brl"), ws.add("brl", [5, 0]), ws.of("brl")
    ([0, 7], 1, [0, 5, 7])
    """

    def __init__(self, p: int) -> None:
        self.p = int(p)
        self.vertices: dict[str, set[int]] = {}
        self.rounds = 0
        self.scans = 0
        self.oracle_time = 0.0

    def of(self, key: str) -> list[int]:
        """The vertices of LMI ``key`` (sorted)."""
        if key not in self.vertices:
            self.vertices[key] = {0, (1 << self.p) - 1}
        return sorted(self.vertices[key])

    def add(self, key: str, new: Sequence[int]) -> int:
        """Adds vertices to LMI ``key``; returns how many were new."""
        have = self.vertices.setdefault(key, {0, (1 << self.p) - 1})
        before = len(have)
        have.update(int(v) for v in new)
        return len(have) - before

    def size(self) -> int:
        """Distinct vertices over all LMIs."""
        return len(set().union(*self.vertices.values())) if self.vertices \
            else min(2, 1 << self.p)

    def summary(self) -> dict[str, Any]:
        """Sizes and counters, for design files and benchmarks."""
        return dict(
            num_params=self.p, vertices=self.size(),
            per_lmi={k: len(v) for k, v in sorted(self.vertices.items())},
            rounds=self.rounds, scans=self.scans,
            oracle_time=round(self.oracle_time, 3))


_SHARED: dict[str, WorkingSet] = {}
_SHARED_MAX = 16


def _fingerprint(model, norm, scheduled, kind):
    h = hashlib.sha1()
    for name in ("A", "Bu", "Bw", "Cz", "Du", "Dw", "rho_lower",
                 "rho_upper"):
        h.update(np.ascontiguousarray(getattr(model, name)).tobytes())
    h.update(f"{norm} {bool(scheduled)} {kind}".encode())
    return h.hexdigest()


def shared_working_set(model: AffineLpvModel, norm: str,
                       scheduled: bool) -> WorkingSet:
    """The working set shared by every cuts solve of this model, norm and
    controller class in this process (the last few kept).

    Parameters
    ----------
    model : AffineLpvModel
    norm : {"hinf", "h2"}
    scheduled : bool

    Returns
    -------
    WorkingSet
    """
    key = _fingerprint(model, norm, scheduled,
                       controller_class(model, scheduled))
    ws = _SHARED.get(key)
    if ws is None:
        if len(_SHARED) >= _SHARED_MAX:
            _SHARED.pop(next(iter(_SHARED)))
        ws = _SHARED[key] = WorkingSet(model.num_params)
    return ws


class CutsLayout(LayoutOps):
    """The decision vector ``v = [x; w_0; v_1..v_p; gamma; z; g]``.

    ``x`` the upper triangle of ``X``, ``w_0`` the selected rows of
    ``W_0``, ``v_j`` the selected rows of ``V_j`` (``W_j = V_j B_j^T``,
    ``B_j`` the identity for the full class, ``R_xj`` for the structured),
    one ``gamma`` per selected actuator, the upper triangle of ``Z`` (H2)
    and ``g`` = gamma0 (minimum-gamma0 H-infinity).
    """

    def __init__(self, *, nx: int, nu: int, nz: int,
                 selected: Sequence[int], bases: Sequence[np.ndarray],
                 with_z: bool, with_g: bool, gram: bool = False,
                 set_sizes: Sequence[int] = (), reduced: int = 0) -> None:
        self.nx, self.nu, self.nz = nx, nu, nz
        self.selected = list(selected)
        self.ns = ns = len(self.selected)
        self.bases = [np.asarray(b, float) for b in bases]
        self.pw = len(self.bases)
        n = 0

        def take(k):
            nonlocal n
            s = slice(n, n + k)
            n += k
            return s

        self.sx = take(nx * (nx + 1) // 2)
        self.sw0 = take(ns * nx)
        self.sv = [take(ns * b.shape[1]) for b in self.bases]
        self.sgam = take(ns)
        self.sz = take(nz * (nz + 1) // 2 if with_z else 0)
        # The Gram bounds G_a ((1 + pw) x (1 + pw), full class only).
        self.ng = (self.pw + 1) * (self.pw + 2) // 2 if gram else 0
        self.sh = take(ns * self.ng)
        self.EG = sym_basis(self.pw + 1) if gram else None
        # The Gram bounds on the working set (structured class): a k x k
        # block per selected actuator, k its working-set size.
        self.set_sizes = list(set_sizes) or [0] * ns
        self.sgs = [take(k * (k + 1) // 2) for k in self.set_sizes]
        self.ig = take(1).start if with_g else None
        # P (reduced x reduced): the bound on the Schur complement of the
        # bounded-real LMI's rows constant over the box (_Config.brl_rows).
        self.nred = int(reduced)
        self.sp = take(self.nred * (self.nred + 1) // 2)
        self.n = n
        self.iu = np.triu_indices(nx)
        self.iuz = np.triu_indices(nz)

    def _sym(self, s, m):
        coef = np.zeros((self.n, m, m))
        coef[s] = sym_basis(m)
        return Affine(np.zeros((m, m)), coef)

    def X(self) -> Affine:
        return self._sym(self.sx, self.nx)

    def P(self) -> Affine:
        """The Schur-complement bound ``P`` (:attr:`_Config.brl_rows`)."""
        return self._sym(self.sp, self.nred)

    def Z(self) -> Affine:
        return self._sym(self.sz, self.nz)

    def W(self, r: np.ndarray, rows: Sequence[int] | None = None) -> Affine:
        """``W(rho)`` (``nu x nx``), or its rows ``rows`` (model indices of
        selected actuators)."""
        rows = self.selected if rows is None else list(rows)
        out = np.zeros((self.n, len(rows), self.nx))
        where = {a: s for s, a in enumerate(self.selected)}
        nx = self.nx
        for i, a in enumerate(rows):
            s = where[a]
            out[self.sw0.start + s * nx + np.arange(nx), i,
                np.arange(nx)] = 1.0
            for j, B in enumerate(self.bases):
                rj = B.shape[1]
                start = self.sv[j].start + s * rj
                out[start:start + rj, i, :] += float(r[j]) * B.T
        if rows == self.selected and len(rows) != self.nu:
            full = np.zeros((self.n, self.nu, nx))
            full[:, self.selected] = out
            out = full
        return Affine(np.zeros(out.shape[1:]), out)

    def G(self, s: int) -> Affine:
        """The Gram bound ``G_s`` of the s-th selected actuator."""
        m = 1 + self.pw
        coef = np.zeros((self.n, m, m))
        start = self.sh.start + s * self.ng
        coef[start:start + self.ng] = self.EG
        return Affine(np.zeros((m, m)), coef)

    def G_set(self, s: int) -> Affine:
        """The working-set Gram bound of the s-th selected actuator."""
        return self._sym(self.sgs[s], self.set_sizes[s])

    def G_set_values(self, v: np.ndarray) -> list[np.ndarray]:
        """Every working-set Gram bound at ``v``."""
        out = []
        for s, k in enumerate(self.set_sizes):
            M = np.zeros((k, k))
            M[np.triu_indices(k)] = v[self.sgs[s]]
            out.append(M + np.triu(M, 1).T)
        return out

    def G_values(self, v: np.ndarray) -> list[np.ndarray]:
        """Every ``G_s`` at ``v`` (empty without the Gram form)."""
        out = []
        m = 1 + self.pw
        iu = np.triu_indices(m)
        for s in range(self.ns if self.ng else 0):
            M = np.zeros((m, m))
            start = self.sh.start + s * self.ng
            M[iu] = v[start:start + self.ng]
            out.append(M + np.triu(M, 1).T)
        return out

    def W_rows(self, s: int) -> Affine:
        """``[w_0; w_1; ...]``: row s of ``W_0, W_1, ...`` (``W_j = V_j
        B_j^T``)."""
        nx, m = self.nx, 1 + self.pw
        coef = np.zeros((self.n, m, nx))
        coef[self.sw0.start + s * nx + np.arange(nx), 0, np.arange(nx)] = 1
        for j, B in enumerate(self.bases):
            rj = B.shape[1]
            start = self.sv[j].start + s * rj
            coef[start:start + rj, 1 + j, :] = B.T
        return Affine(np.zeros((m, nx)), coef)

    def unpack(
        self, v: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        X = np.zeros((self.nx, self.nx))
        X[self.iu] = v[self.sx]
        X = X + np.triu(X, 1).T
        W = np.zeros((1 + self.pw, self.nu, self.nx))
        W[0, self.selected] = v[self.sw0].reshape(self.ns, self.nx)
        for j, B in enumerate(self.bases):
            Vj = v[self.sv[j]].reshape(self.ns, B.shape[1])
            W[1 + j, self.selected] = Vj @ B.T
        gammas = np.zeros(self.nu)
        gammas[self.selected] = v[self.sgam]
        Z = None
        if self.sz.stop > self.sz.start:
            Z = np.zeros((self.nz, self.nz))
            Z[self.iuz] = v[self.sz]
            Z = Z + np.triu(Z, 1).T
        return X, W, gammas, Z


@dataclass
class _Config:
    """What decides which LMIs there are (shared by the program and the
    oracle)."""

    norm: str
    gamma0: float
    minimise_gamma0: bool
    eliminated: bool
    gramian_imposed: bool
    bw_const: bool
    gram_form: bool = False
    set_gram: bool = False
    varies: dict[str, bool] = field(default_factory=dict)
    # The vertex form's H2 congruence (rows of z without u, s0, and the
    # others, s1): the same split LMI, so the same margin's effect.
    s0: Any = None
    s1: Any = None
    # The bounded-real LMI's rows that vary over the box when the others
    # (w, z) are constant (else None). Then M_v = [[A_v, B^T], [B, C]] < 0
    # at every vertex iff, with one P, A_v + P < 0 at every vertex and
    # [[-P, B^T], [B, C]] <= 0 (P >= -B^T C^-1 B, C < 0): the working set's
    # blocks have the varying rows only (the wing: nx rows, not nx + nz)
    # and one LMI ("brlschur") carries the constant rows. Exact: given a
    # point of the full LMIs, P = -B^T C^-1 B + e I (the reduction the
    # oracle makes numerically, box_scan.reduce_constant_rows).
    brl_rows: Any = None


def _config(model, *, norm, gamma0, pw, minimise_gamma0, reductions,
            full):
    dep = model.depends_on_parameter
    varies_bw = dep("Bw") or dep("Dw")
    eliminated = (reductions.eliminate_w and norm == "hinf"
                  and not varies_bw and not minimise_gamma0)
    implied = reductions.drop_implied and eliminated and gamma0 <= 1.0
    varies_he = pw > 0 or dep("A") or dep("Bu")
    varies_f = dep("Cz") or dep("Du") or (pw > 0 and bool(np.any(model.Du)))
    # z rows without u (Du = 0 and Cz constant over the box).
    no_u = ~np.any(model.Du != 0, axis=(0, 2)) & ~np.any(model.Cz[1:] != 0,
                                                         axis=(0, 2))
    # The w and z rows of the bounded-real LMI are constant over the box
    # when Bw, Dw, Cz and Du W(rho) are.
    const_wz = not (varies_f or dep("Bw") or dep("Dw"))
    brl_rows = (np.arange(model.nx) if REDUCE_ROWS
                and norm == "hinf" and pw > 0 and const_wz else None)
    return _Config(
        brl_rows=brl_rows,
        norm=norm, gamma0=gamma0, minimise_gamma0=minimise_gamma0,
        eliminated=eliminated, gramian_imposed=not implied,
        bw_const=not dep("Bw"),
        # The vertex form's Gram form of the per-actuator blocks (full W
        # only: G_a has (1 + p)(2 + p)/2 entries): one LMI per actuator and
        # a linear inequality per vertex of the working set.
        gram_form=bool(reductions.gram and pw > 0 and (
            full or (STRUCTURED_GRAM and model.num_params
                     <= EXHAUSTIVE_MAX_PARAMS))),
        # The structured class: the per-actuator blocks of the working set
        # in one Gram LMI per actuator, [[-G, W_V], [*, -X]] < 0 with
        # W_V = [w_a(rho_v)]_v and G_vv < gamma_a (exact, as the vertex
        # form's Gram form: G = W_V X^-1 W_V^T + e I), one cone per
        # actuator instead of one per vertex.
        set_gram=bool(reductions.gram and pw > 0 and not full and not (
            STRUCTURED_GRAM and model.num_params <= EXHAUSTIVE_MAX_PARAMS)),
        s0=(np.flatnonzero(no_u) if reductions.h2_congruence and norm == "h2"
            and np.any(no_u) else None),
        s1=np.flatnonzero(~no_u),
        varies=dict(gramlmi=False, brlschur=False,
                    brl=varies_he or varies_f or varies_bw,
                    h2=varies_f, gram=varies_he or dep("Bw"), act=pw > 0))


def _numeric(key, cfg, m, X, Wr, gammas, Z, g, extra=None):
    """The LMI ``key`` at one frozen model ``m`` and point (numpy;
    ``extra``: ``(W, G)`` for the Gram LMIs)."""
    if key.startswith("gramlmi"):
        a = int(key.split()[1])
        W, G = extra
        What = W[:, a]
        return np.block([[-G[a], What], [What.T, -X]])
    HE = m.A @ X + m.Bu @ Wr
    HE = HE + HE.T
    F = m.Cz @ X + m.Du @ Wr
    nw, nz = m.Bw.shape[1], m.Cz.shape[0]
    if key == "brl" and cfg.eliminated:
        B21 = F + m.Dw @ m.Bw.T / g
        return np.block([[HE + m.Bw @ m.Bw.T / g, B21.T],
                         [B21, -g * np.eye(nz) + m.Dw @ m.Dw.T / g]])
    if key == "brl":
        return np.block([[HE, m.Bw, F.T], [m.Bw.T, -g * np.eye(nw), m.Dw.T],
                         [F, m.Dw, -g * np.eye(nz)]])
    if key == "gram" and cfg.bw_const:
        return HE + m.Bw @ m.Bw.T
    if key == "gram":
        return np.block([[HE, m.Bw], [m.Bw.T, -np.eye(nw)]])
    if key == "h2" and cfg.s0 is not None:
        # The vertex form's congruence z0 <- z0 + C0 x (exact).
        s0, s1 = cfg.s0, cfg.s1
        C0, F1 = m.Cz[s0], F[s1]
        B00 = -Z[np.ix_(s0, s0)] + C0 @ X @ C0.T
        B10 = -Z[np.ix_(s1, s0)] + F1 @ C0.T
        k0, nx = s0.size, X.shape[0]
        return np.block([[B00, B10.T, np.zeros((k0, nx))],
                         [B10, -Z[np.ix_(s1, s1)], F1],
                         [np.zeros((nx, k0)), F1.T, -X]])
    if key == "h2":
        return np.block([[-Z, F], [F.T, -X]])
    a = int(key.split()[1])
    row = Wr[a:a + 1]
    return np.block([[np.array([[-gammas[a]]]), row], [row.T, -X]])


def _affine(key, cfg, m, lay, r, reduce=True):
    """The LMI ``key`` at the frozen model ``m`` (parameter ``r``) as an
    Affine of the decision vector (the vertex form's blocks; with
    ``reduce``, the bounded-real LMI's varying rows plus ``P`` and the
    constant rows' LMI ``brlschur``: :attr:`_Config.brl_rows`)."""
    if cfg.brl_rows is not None and key in ("brl", "brlschur") and reduce:
        full = _affine("brl", cfg, m, lay, r, reduce=False)
        R = cfg.brl_rows
        K = np.setdiff1d(np.arange(full.const.shape[0]), R)
        if key == "brl":
            return submatrix(full, R, R) + lay.P()
        return block_matrix([[-lay.P()], [submatrix(full, K, R),
                                          submatrix(full, K, K)]], lay.n)
    n = lay.n
    X = lay.X()
    if key.startswith("gramlmi"):
        s_ = lay.selected.index(int(key.split()[1]))
        return block_matrix([[-lay.G(s_)], [lay.W_rows(s_).T, -X]], n)
    if key.startswith("act"):
        a = int(key.split()[1])
        s_ = lay.selected.index(a)
        gam = lay.scalar(lay.sgam.start + s_)
        return block_matrix([[-gam], [lay.W(r, rows=[a]).T, -X]], n)
    W = lay.W(r)
    HE = (X.lmul(m.A) + W.lmul(m.Bu)).he()
    F = X.lmul(m.Cz) + W.lmul(m.Du)
    nw, nz = m.Bw.shape[1], m.Cz.shape[0]
    if key == "brl" and cfg.eliminated:
        g = cfg.gamma0
        return block_matrix([
            [HE + Affine.constant(m.Bw @ m.Bw.T / g, n)],
            [F + Affine.constant(m.Dw @ m.Bw.T / g, n),
             Affine.constant(-g * np.eye(nz) + m.Dw @ m.Dw.T / g, n)]], n)
    if key == "brl":
        if cfg.minimise_gamma0:
            G_w = lay.scaled_identity(lay.ig, nw, -1.0)
            G_z = lay.scaled_identity(lay.ig, nz, -1.0)
        else:
            G_w = Affine.constant(-cfg.gamma0 * np.eye(nw), n)
            G_z = Affine.constant(-cfg.gamma0 * np.eye(nz), n)
        return block_matrix([[HE], [Affine.constant(m.Bw.T, n), G_w],
                             [F, Affine.constant(m.Dw, n), G_z]], n)
    if key == "gram" and cfg.bw_const:
        return HE + Affine.constant(m.Bw @ m.Bw.T, n)
    if key == "gram":
        return block_matrix([[HE], [Affine.constant(m.Bw.T, n),
                                    Affine.constant(-np.eye(nw), n)]], n)
    assert key == "h2"
    if cfg.s0 is not None:
        # As vertex.py: [[-Z00 + C0 X C0^T, -Z01 + C0 F1^T, 0],
        # [*, -Z11, F1], [0, F1^T, -X]] < 0, congruent to the output LMI.
        s0, s1 = cfg.s0, cfg.s1
        Z = lay.Z()
        C0 = m.Cz[s0]
        F1 = take_rows(F, s1)
        B00 = -submatrix(Z, s0, s0) + X.lmul(C0).rmul(C0.T)
        B10 = -submatrix(Z, s1, s0) + F1.rmul(C0.T)
        return block_matrix([[B00], [B10, -submatrix(Z, s1, s1)],
                             [None, F1.T, -X]], n)
    return block_matrix([[-lay.Z()], [F.T, -X]], n)


def _keys(cfg, selected, imposed_only=True):
    """The LMIs of the problem: (key, imposed)."""
    out = []
    if cfg.norm == "hinf":
        out.append(("brl", True))
    else:
        out.append(("h2", True))
    out.append(("gram", cfg.gramian_imposed))
    out += [(f"act {a}", True) for a in selected]
    if cfg.gram_form:
        out += [(f"gramlmi {a}", True) for a in selected]
    if cfg.brl_rows is not None:
        out.append(("brlschur", True))
    return [(k, imp) for k, imp in out if imp or not imposed_only]


def _varies(cfg, key):
    return cfg.varies[key.split()[0]]


def _rho(model, k):
    lo, hi = model.rho_lower, model.rho_upper
    return lo + vertex_bits([k], model.num_params)[0] * (hi - lo)


class CutsProblem(LmiProblem):
    """An LmiProblem whose vertex LMIs are those of a working set; its
    program is assembled one LMI at a time (no stack of all kept) and its
    numpy check evaluates the same LMIs at the point."""

    def __init__(self, *, model: AffineLpvModel, cfg: _Config,
                 layout: CutsLayout, vertices: dict[str, list[int]],
                 delta: float, linear: list[tuple[str, np.ndarray, float,
                                                  float]],
                 cost: np.ndarray, gamma_ub: float) -> None:
        # One record carries the margin (gamma0.margin reads it).
        n = layout.n
        record = Lmi("vertex LMIs of the working set",
                     Affine(np.zeros((1, 1)), np.zeros((n, 1, 1))), delta)
        super().__init__(layout=layout, lmis=[record], linear=linear,
                         cost=cost, gamma_ub=gamma_ub, formulation="cuts")
        self.model, self.cfg = model, cfg
        self.vertices = vertices
        self.delta = delta

    def items(self) -> Iterator[tuple[str, int]]:
        """(key, vertex) of every imposed LMI (in the Gram form the
        per-actuator blocks are linear inequalities instead; with the
        working-set Gram form, vertex -1: one LMI over its vertices)."""
        for key, vs in self.vertices.items():
            if self.cfg.gram_form and key.startswith("act"):
                continue
            if self.cfg.set_gram and key.startswith("act"):
                yield key, -1
                continue
            for k in vs:
                yield key, k

    def _set_affine(self, key):
        lay = self.layout
        assert isinstance(lay, CutsLayout)
        a = int(key.split()[1])
        s_ = lay.selected.index(a)
        rows = []
        for k in self.vertices[key]:
            r = _rho(self.model, k)
            rows.append(lay.W(r, rows=[a]))
        WV = Affine(np.concatenate([q.const for q in rows], axis=0),
                    np.concatenate([q.coef for q in rows], axis=1))
        return block_matrix([[-lay.G_set(s_)], [WV.T, -lay.X()]], lay.n)

    def _set_numeric(self, key, X, W, GS):
        a = int(key.split()[1])
        s_ = self.layout.selected.index(a)
        WV = np.array([W[0, a] + np.tensordot(_rho(self.model, k)[:W.shape[
            0] - 1], W[1:, a], axes=1) for k in self.vertices[key]])
        return np.block([[-GS[s_], WV], [WV.T, -X]])

    def num_lmis_text(self) -> str:
        """How many vertex LMIs the program imposes (for progress)."""
        return f"{sum(1 for _ in self.items())} vertex LMIs"

    def to_program(self) -> tuple[MathematicalProgram, np.ndarray, int]:
        return _program(self)

    def point(self, v: np.ndarray) -> tuple[Any, ...]:
        """(X, W, gammas, Z, g, G) at ``v`` (this problem's coordinates;
        ``G`` the Gram bounds by model actuator index, or {})."""
        lay = self.layout
        assert isinstance(lay, CutsLayout)
        X, W, gammas, Z = lay.unpack(v)
        g = float(v[lay.ig]) if lay.ig is not None else self.cfg.gamma0
        G = dict(zip(lay.selected, lay.G_values(v), strict=False))
        return X, W, gammas, Z, g, G

    def violations(self, v: np.ndarray) -> list[str]:
        X, W, gammas, Z, g, G = self.point(v)
        lay = self.layout
        assert isinstance(lay, CutsLayout)
        GS = lay.G_set_values(v)
        bad = []
        for key, k in self.items():
            if key == "brlschur":
                # Auxiliary (P): the full bounded-real LMI is checked
                # at each vertex below.
                continue
            if k < 0:
                M = self._set_numeric(key, X, W, GS)
                lam = float(np.linalg.eigvalsh(0.5 * (M + M.T))[-1])
                if not lam < -STRICT * max(1.0, float(np.max(np.abs(M)))):
                    bad.append(f"{key} Gram LMI on its working set: max "
                               f"eigenvalue {lam:.3g} (must be < 0)")
                continue
            r = _rho(self.model, k)
            Wr = W[0] + np.tensordot(r[:W.shape[0] - 1], W[1:], axes=1)
            M = _numeric(key, self.cfg, self.model.evaluate(r), X, Wr,
                         gammas, Z, g, extra=(W, G))
            lam = float(np.linalg.eigvalsh(0.5 * (M + M.T))[-1])
            tol = STRICT * max(1.0, float(np.max(np.abs(M))))
            if not lam < -tol:
                bad.append(f"{key} LMI at vertex {k}: max eigenvalue "
                           f"{lam:.3g} (must be < 0; imposed <= "
                           f"{-self.delta:.3g})")
        return bad + bound_violations(self, v)


def _program(problem):
    """The MathematicalProgram of a CutsProblem, one LMI at a time."""
    lay = problem.layout
    prog = MathematicalProgram()
    v = prog.NewContinuousVariables(lay.n, "v")
    count = 0
    for key, k in problem.items():
        if k < 0:
            M = problem._set_affine(key)
        else:
            r = _rho(problem.model, k)
            M = _affine(key, problem.cfg, problem.model.evaluate(r), lay, r)
        used = np.flatnonzero(np.any(M.coef != 0, axis=(1, 2)))
        m = M.const.shape[0]
        shift = np.full(m, problem.delta)
        if key == "brlschur":
            # [[P, -B^T], [-B, -C - delta I]] >= 0 and A_v + P <= -delta I
            # are M_v <= -delta I, the vertex form's margin exactly.
            shift[:problem.layout.nred] = 0.0
        F = [-M.const - np.diag(shift)]
        F.extend(-M.coef[used])
        prog.AddLinearMatrixInequalityConstraint(F, v[used])
        count += 1
        del M, F
    if lay.ns:
        prog.AddBoundingBoxConstraint(0.0, problem.gamma_ub, v[lay.sgam])
    if problem.linear:
        A = np.array([a for _, a, _, _ in problem.linear])
        b = np.array([b - d for _, _, b, d in problem.linear])
        used = np.flatnonzero(np.any(A != 0, axis=0))
        prog.AddLinearConstraint(A[:, used], np.full(b.size, -np.inf),
                                 b, v[used])
    used = np.flatnonzero(problem.cost)
    if used.size:
        prog.AddLinearCost(problem.cost[used], 0.0, v[used])
    return prog, v, count


def _families(model, cfg, selected, X, W, gammas, Z, g):
    """Per varying LMI key: (M at theta = 0, D_j) of the point."""
    p = model.num_params
    lo, hi = model.rho_lower, model.rho_upper
    pw = W.shape[0] - 1

    def Wr(r):
        return W[0] + np.tensordot(r[:pw], W[1:], axes=1)

    out = {}
    keys = [k for k, _ in _keys(cfg, selected) if _varies(cfg, k)
            and not k.startswith("act")]
    m_lo = model.evaluate(lo)
    for key in keys:
        M0 = _numeric(key, cfg, m_lo, X, Wr(lo), gammas, Z, g)
        D = np.empty((p,) + M0.shape)
        for j in range(p):
            r = lo.copy()
            r[j] = hi[j]
            D[j] = _numeric(key, cfg, model.evaluate(r), X, Wr(r), gammas,
                            Z, g) - M0
        out[key] = (M0, D)
    return out


def vertex_violations(model: AffineLpvModel, cfg: Any,
                      selected: Sequence[int], X: np.ndarray,
                      W: np.ndarray, gammas: np.ndarray,
                      Z: np.ndarray | None, g: float,
                      G: dict[int, np.ndarray] | None = None, *,
                      top: int = 8,
                      exhaustive_max: int = EXHAUSTIVE_MAX_PARAMS,
                      ) -> tuple[dict[str, list[tuple[float, int]]], bool]:
    """The oracle: the most violated vertices of every LMI at a point.

    Parameters
    ----------
    model : AffineLpvModel
        In the coordinates of the point.
    cfg : object
        The problem's LMI configuration (``CutsProblem.cfg``).
    selected : list of int
    X, W, gammas, Z : numpy.ndarray
        The point (``Z`` None for H-infinity).
    g : float
        gamma0 (the variable's value when minimising it).
    G : dict, optional
        The Gram bounds by actuator (the Gram form: the per-actuator
        blocks are then ``r^T G_a r < gamma_a``).
    top : int, optional
        Violated vertices returned per LMI, worst first.
    exhaustive_max : int, optional
        Enumerate up to this many parameters, branch and bound beyond.

    Returns
    -------
    (dict, bool)
        LMI key -> ``[(value, vertex), ...]`` (the Schur-reduced largest
        eigenvalue, or ``q_a - gamma_a`` for an actuator; > -tolerance
        means violated), and whether every vertex was decided.
    """
    p = model.num_params
    found: dict[str, list[tuple[float, int]]] = {}
    decided = True
    for key, (M0, D) in _families(model, cfg, selected, X, W, gammas, Z,
                                  g).items():
        tau = STRICT * max(1.0, float(np.max(np.abs(M0)))
                           + float(np.sum(np.max(np.abs(D), axis=(1, 2)))))
        fam = reduce_constant_rows(M0, D, shift=tau)
        if p <= exhaustive_max:
            res = scan_vertices(fam, top=top)
        else:
            res = branch_and_bound(fam, top=top)
        decided &= res.proved
        if res.worst:
            found[key] = res.worst
    pw = W.shape[0] - 1
    if cfg.varies["act"] and selected and cfg.gram_form:
        lo, d = model.rho_lower, model.rho_upper - model.rho_lower
        assert G is not None  # (the Gram form's point carries them)
        # r = [1; rho] = T [1; theta] on the vertices.
        T = np.zeros((1 + pw, 1 + pw))
        T[0, 0] = 1.0
        T[1:, 0] = lo[:pw]
        T[1:, 1:] = np.diag(d[:pw])
        Qs = np.array([T.T @ G[a] @ T for a in selected])
        cs = np.array([gammas[a] - STRICT * max(1.0, abs(gammas[a]))
                       for a in selected])
        # (The Gram form is for p <= EXHAUSTIVE_MAX_PARAMS only: every
        # vertex is enumerated.)
        results = scan_quadratic(QuadraticFamily(Qs, cs), top=top)
        for a, res in zip(selected, results, strict=True):
            if res.worst:
                found[f"act {a}"] = res.worst
    elif cfg.varies["act"] and selected:
        lo, d = model.rho_lower, model.rho_upper - model.rho_lower
        # w_a(theta) = w_a(lo) + sum_j theta_j d_j W_j[a]: What in theta.
        W_lo = W[0] + np.tensordot(lo[:pw], W[1:], axes=1)
        tau = STRICT * max(1.0, float(np.max(np.abs(X))),
                           float(np.max(gammas)))
        Xs = X - tau * np.eye(X.shape[0])
        try:
            L = np.linalg.cholesky(Xs)
        except np.linalg.LinAlgError:
            return {f"act {a}": [(np.inf, 0)] for a in selected}, decided
        Q, c = [], []
        for a in selected:
            What = np.vstack([W_lo[a]] + [d[j] * W[1 + j, a]
                                          for j in range(pw)])
            Y = np.linalg.solve(L, What.T)
            Q.append(Y.T @ Y)
            c.append(gammas[a] - tau)
        if p <= exhaustive_max:
            results = scan_quadratic(QuadraticFamily(np.array(Q),
                                                     np.array(c)), top=top)
        else:
            results = []
            for a in selected:
                # The un-reduced block, affine in theta: branch and bound.
                row0 = W_lo[a:a + 1]
                M0 = np.block([[np.array([[-gammas[a] + tau]]), row0],
                               [row0.T, -Xs]])
                D = np.zeros((pw,) + M0.shape)
                for j in range(pw):
                    D[j, 0, 1:] = D[j, 1:, 0] = d[j] * W[1 + j, a]
                results.append(branch_and_bound(
                    reduce_constant_rows(M0, D), top=top))
        for a, res in zip(selected, results, strict=True):
            decided &= res.proved
            if res.worst:
                found[f"act {a}"] = res.worst
    return found, decided


def _data_scale(model, cfg, lay, selected):
    """The vertex form's margin scale: the largest ``|entry|`` of every
    LMI's constant and coefficient matrices over all ``2**p`` vertices
    (each entry is affine in rho, so its extremes are found from the
    vertex ``rho_lower`` and the ``p`` edges from it)."""
    p = model.num_params
    lo, hi = model.rho_lower, model.rho_upper
    best = 1.0
    for key, _ in _keys(cfg, selected, imposed_only=False):
        if key.startswith("act") or key == "brlschur":
            continue
        M = _affine(key, cfg, model.evaluate(lo), lay, lo, reduce=False)
        if not _varies(cfg, key) or p == 0:
            best = max(best, float(np.max(np.abs(M.const), initial=0.0)),
                       float(np.max(np.abs(M.coef), initial=0.0)))
            continue
        top_c, bot_c = M.const.copy(), M.const.copy()
        top_k, bot_k = M.coef.copy(), M.coef.copy()
        for j in range(p):
            r = lo.copy()
            r[j] = hi[j]
            Mj = _affine(key, cfg, model.evaluate(r), lay, r, reduce=False)
            dc, dk = Mj.const - M.const, Mj.coef - M.coef
            top_c += np.maximum(dc, 0)
            bot_c += np.minimum(dc, 0)
            top_k += np.maximum(dk, 0)
            bot_k += np.minimum(dk, 0)
            del Mj, dc, dk
        best = max(best, float(np.max(np.abs(top_c))),
                   float(np.max(np.abs(bot_c))),
                   float(np.max(np.abs(top_k))),
                   float(np.max(np.abs(bot_k))))
    if selected:
        # The per-actuator blocks: entries 1 (gamma, X) and the W_j
        # coefficients rho_j B_j.
        ends = np.maximum(np.abs(lo), np.abs(hi))
        for j, B in enumerate(lay.bases):
            best = max(best, float(ends[j] * np.max(np.abs(B), initial=0)))
    return best


class CutsBuilder:
    """``build(t, eps)``: the working-set program in the coordinates
    ``x = t x~`` with the margin ``eps`` (the LmiBuilder protocol of
    :mod:`drake_sparse.lmi.formulations`), and what the cut loop needs.

    Parameters
    ----------
    model : AffineLpvModel
    working_set : WorkingSet
    norm, gamma0, gamma_ub, alpha, selected, pw, minimise_gamma0,
    reductions
        As :func:`drake_sparse.lmi.formulations.make_builder`'s.
    """

    factors = None

    def __init__(self, model: AffineLpvModel, *, working_set: WorkingSet,
                 norm: str, gamma0: float, gamma_ub: float,
                 alpha: np.ndarray, selected: Sequence[int], pw: int,
                 minimise_gamma0: bool, reductions: Reductions) -> None:
        self.model = model
        self.working_set = working_set
        self.selected = list(selected)
        self.norm, self.gamma0, self.gamma_ub = norm, gamma0, gamma_ub
        self.alpha = alpha
        self.minimise_gamma0 = minimise_gamma0
        self.cls = controller_class(model, pw > 0)
        if pw == 0:
            self.bases: list[np.ndarray] = []
        elif self.cls == "full":
            self.bases = [np.eye(model.nx)] * pw
        else:
            self.bases = [f.R[:model.nx] for f in parameter_factors(model)]
        self.cfg = _config(model, norm=norm, gamma0=gamma0, pw=pw,
                           minimise_gamma0=minimise_gamma0,
                           reductions=reductions, full=self.cls == "full")
        self._scale: dict[float, float] = {}
        # The corners 0 and 1 alone bound each W_j[a] when the columns of
        # the B_j are independent (the structured class on the wing).
        cols = np.hstack(self.bases) if self.bases else np.zeros((0, 0))
        self._separated = bool(
            self.bases and self.cls == "structured"
            and np.linalg.matrix_rank(cols) == cols.shape[1])

    def layout(self, set_sizes: Sequence[int] = ()) -> CutsLayout:
        m = self.model
        return CutsLayout(nx=m.nx, nu=m.nu, nz=m.nz, selected=self.selected,
                          bases=self.bases, with_z=self.norm == "h2",
                          with_g=self.minimise_gamma0
                          and self.norm == "hinf",
                          gram=self.cfg.gram_form, set_sizes=set_sizes,
                          reduced=0 if self.cfg.brl_rows is None
                          else self.cfg.brl_rows.size)

    def vertices(self) -> dict[str, list[int]]:
        """The working set of every imposed LMI (vertex 0 alone for an
        LMI constant over the box)."""
        out = {}
        p = self.model.num_params
        for key, _ in _keys(self.cfg, self.selected):
            if p and _varies(self.cfg, key):
                if key.startswith("act") and self.cfg.gram_form and (
                        p <= GRAM_ALL_VERTICES and self.cls == "full"):
                    # Linear inequalities only: all of them, no rounds.
                    out[key] = list(range(1 << p))
                    continue
                if key.startswith("act") and (self.cfg.gram_form
                                              or not self._separated):
                    # w_a(rho) at the corner 0, the edges e_j and the far
                    # corner bound every W_j[a]: with the two corners only,
                    # the first relaxations' feasible sets are unbounded
                    # (CVXOPT then runs to its iteration limit).
                    self.working_set.add(key, [1 << j for j in range(p)])
                out[key] = self.working_set.of(key)
            else:
                out[key] = [0]
        return out

    def __call__(self, t: float, eps: float) -> CutsProblem:
        model = in_coordinates(self.model, t)
        vertices = self.vertices()
        lay = self.layout([len(vertices[f"act {a}"]) for a in self.selected]
                          if self.cfg.set_gram else ())
        if t not in self._scale:
            self._scale[t] = _data_scale(model, self.cfg, lay,
                                         self.selected)
        delta = eps * self._scale[t]
        cost, linear = lay.objective(
            norm=self.norm, gamma0=self.gamma0, alpha=self.alpha,
            selected=self.selected, minimise_gamma0=self.minimise_gamma0)
        if self.cfg.set_gram:
            for s_, a in enumerate(self.selected):
                k = lay.set_sizes[s_]
                for i in range(k):
                    # G_vv <= gamma_a - delta (linear).
                    row = np.zeros(lay.n)
                    start = lay.sgs[s_].start
                    # Position of (i, i) in the upper triangle, row-major.
                    row[start + i * k - i * (i - 1) // 2] = 1.0
                    row[lay.sgam.start + s_] = -1.0
                    linear.append((f"actuator {a} Gram bound at vertex "
                                   f"{vertices[f'act {a}'][i]}", row, 0.0))
        if self.cfg.gram_form:
            pw = lay.pw
            assert lay.EG is not None  # (the Gram form)
            for s_, a in enumerate(self.selected):
                for k in vertices.get(f"act {a}", []):
                    # r^T G_a r <= gamma_a - delta, r = [1; rho] (linear).
                    rr = np.concatenate([[1.0], _rho(model, k)[:pw]])
                    row = np.zeros(lay.n)
                    start = lay.sh.start + s_ * lay.ng
                    row[start:start + lay.ng] = np.einsum(
                        "i,kij,j->k", rr, lay.EG, rr)
                    row[lay.sgam.start + s_] = -1.0
                    linear.append((f"actuator {a} Gram bound at vertex {k}",
                                   row, 0.0))
        return CutsProblem(
            model=model, cfg=self.cfg, layout=lay, vertices=vertices,
            delta=delta, linear=[(nm, a, b, delta) for nm, a, b in linear],
            cost=cost, gamma_ub=self.gamma_ub)


def solve_cuts(build: CutsBuilder, name: str, options: SolverOptions,
               on_failure: Callable[[], object] | None = None,
               retries: bool = True,
               progress: Callable[[str], Any] | None = None) -> Attempt:
    """Solves on the working set, adds violated vertices, repeats.

    Each round is :func:`~drake_sparse.lmi.solve.solve_with_retries` on
    the current working set; its good point goes to the oracle
    (:func:`vertex_violations`, at all ``2**p`` vertices or by branch and
    bound); violated vertices are added (:data:`ADD_PER_ROUND` to
    :data:`GROWTH` times the working set per LMI, worst first) and the
    program solved again. Returns the first attempt whose point holds at
    every vertex, else a failed attempt (its ``violations`` name the
    vertices): a point that holds only on the working set is never
    returned as good.

    Parameters
    ----------
    build : CutsBuilder
    name : str
        The solver.
    options : SolverOptions
    on_failure : callable, optional
        As :func:`~drake_sparse.lmi.solve.solve_with_retries`'s (called
        at most once over all rounds).
    retries : bool, optional
        As :func:`~drake_sparse.lmi.solve.solve_with_retries`'s.
    progress : callable, optional
        One line per round (default: logged at DEBUG).

    Returns
    -------
    Attempt
    """
    say = progress if progress is not None else _log.debug
    ws = build.working_set

    def scan(att: Attempt, rnd: int) -> list[str] | None:
        problem = att.problem
        assert isinstance(problem, CutsProblem) and att.v is not None
        if not problem.model.num_params:
            return []
        t0 = time.perf_counter()
        X, W, gammas, Z, g, G = problem.point(att.v)
        quota = {key: max(ADD_PER_ROUND, int(GROWTH * len(vs)))
                 for key, vs in problem.vertices.items()}
        found, decided = vertex_violations(
            problem.model, problem.cfg, build.selected, X, W, gammas, Z, g,
            G=G, top=max(quota.values(), default=ADD_PER_ROUND))
        dt = time.perf_counter() - t0
        ws.scans += 1
        ws.oracle_time += dt
        # Only the LMIs the program imposes count (an implied Gramian
        # bound is not one of them).
        imposed = dict(_keys(problem.cfg, build.selected))
        found = {k: v for k, v in found.items() if imposed.get(k)}
        added = 0
        for key, worst in found.items():
            added += ws.add(key, [k for _, k in worst[:quota.get(
                key, ADD_PER_ROUND)]])
        say(f"[cuts] round {rnd}: {problem.num_lmis_text()} imposed, "
            f"solve {att.solver_time:.2f} s ({att.iterations} iterations), "
            f"violated: " + (", ".join(
                f"{k} ({len(v)}{'+' if len(v) >= quota.get(k, 8) else ''}"
                f", worst {v[0][0]:.2g})"
                for k, v in found.items()) or "none")
            + f"; {added} added, oracle {dt:.2f} s")
        if not found and decided:
            att.status += (f" (cuts: {rnd + 1} rounds, working set "
                           f"{ws.size()} of 2**{ws.p} vertices)")
            return []
        ws.rounds += 1
        if not found or not added:
            # Undecided (the branch and bound ran out) or nothing new to
            # add: the point is not certified on the box.
            why = ("the oracle could not decide every vertex (branch and "
                   "bound node budget)" if not found else
                   "violated vertices already in the working set")
            return [f"cuts: {why}"] + [
                f"{k} LMI violated at vertex {w[0][1]} ({w[0][0]:.3g})"
                for k, w in found.items()]
        return None

    return solve_in_rounds(build, name, options, scan=scan,
                           max_rounds=MAX_ROUNDS, label="cuts",
                           on_failure=on_failure, retries=retries)


def solve_in_rounds(
    build: Any, name: str, options: SolverOptions, *,
    scan: Callable[[Attempt, int], list[str] | None], max_rounds: int,
    label: str, on_failure: Callable[[], object] | None = None,
    retries: bool = True,
) -> Attempt:
    """The vertex generation's loop, shared by every form that has one.

    Each round is :func:`~drake_sparse.lmi.solve.solve_with_retries` on
    ``build``'s current working set; a good point goes to ``scan(attempt,
    round)``, which adds the vertices it violates to the working set and
    returns ``None`` to solve again, ``[]`` when the point holds at every
    vertex (the attempt is returned), or the reasons it cannot be
    certified (the attempt is returned failed with them as its
    ``violations``). ``on_failure`` is called at most once over all
    rounds; the solver time is summed over them. After ``max_rounds``
    rounds the attempt fails ("<label>: still violated after ...").

    Parameters
    ----------
    build : object
        The program builder (``working_set`` and the builder protocol of
        :func:`~drake_sparse.lmi.solve.solve_with_retries`).
    name : str
        The solver.
    options : SolverOptions
    scan : callable
        As above.
    max_rounds : int
    label : str
        Names the form in the failure message.
    on_failure : callable, optional
    retries : bool, optional
        As :func:`~drake_sparse.lmi.solve.solve_with_retries`'s.

    Returns
    -------
    Attempt
    """
    hooks = [on_failure]

    def once():
        if hooks[0] is not None:
            hook, hooks[0] = hooks[0], None
            hook()

    spent = 0.0
    att = None
    for rnd in range(max_rounds):
        att = solve_with_retries(build, name, options, on_failure=once,
                                 retries=retries)
        spent += att.solver_time
        att.solver_time = spent
        if not att.ok:
            return att
        reasons = scan(att, rnd)
        if reasons is None:
            continue
        if reasons:
            att.violations = reasons
            att.outcome = Outcome.FAILED
        return att
    assert att is not None
    att.violations = [f"{label}: still violated after {max_rounds} rounds"]
    att.outcome = Outcome.FAILED
    return att

