"""Parameter-dependent Lyapunov functions with rate bounds (vertex form).

The paper's Theorems 1 and 2 use one constant ``X`` for the whole box: a
single quadratic Lyapunov function, which allows the parameter to vary
arbitrarily fast and is the most conservative of the methods the paper
lists. With rate bounds ``|d rho_j/dt| <= nu_j`` (the model's
``rate_bounds``) the Lyapunov matrix may depend on the parameters,

.. math::

    X(\\rho) = X_0 + \\sum_{j \\in J} \\rho_j X_j, \\qquad
    J = \\{j : \\nu_j < \\infty\\},

(Wu, Yang, Packard and Becker 1996; Apkarian and Adams 1998), with the gain
``K(rho) = W(rho) X(rho)^-1`` evaluated online by the controller.

Derivation of the rate term. ``X`` is the *inverse* Lyapunov matrix of the
theorems: ``V(x) = x^T P(rho) x`` with ``P = X^-1``. Along trajectories,
``dV/dt = x^T (dP/dt + He(P Acl)) x + ...`` with ``dP/dt = -X^-1 (dX/dt)
X^-1``; the congruence with ``X`` that turns the theorems' ``He(P Acl)``
into ``He(Acl X) = He(A X + Bu W)`` turns ``X dP/dt X`` into ``-dX/dt``.
So the (1, 1) block ``He(A X + Bu W)`` of the bounded-real LMI and of the
Gramian bound becomes ``He(A(rho) X(rho) + Bu W(rho)) - dX/dt`` with
``dX/dt = sum_j (d rho_j/dt) X_j`` (Wu et al. 1996, Eq. (12), in the
same inverse form). It is affine in ``d rho/dt`` and independent of
``rho``, so it is imposed at the vertices of the rate box ``[-nu_j,
nu_j]``: the LMIs hold at the ``2**p * 2**|J|`` vertices of the
``(rho, d rho/dt)`` box. With every ``nu_j = inf`` (the default) ``J`` is
empty and this is today's constant ``X`` (:mod:`drake_sparse.lmi.vertex`);
``nu_j = 0`` is a constant but unknown parameter (``X_j`` free, no rate
term).

Multi-convexity (Gahinet, Apkarian and Chilali 1996, IEEE TAC 41(3),
Lemma 3.1 and Theorem 3.2). ``A(rho) X(rho)`` is quadratic in rho, so the
vertices alone do not cover the box. A matrix function whose second
derivative along each coordinate is positive semidefinite (multi-convex)
attains its largest eigenvalue over a box at a vertex, so
``M(rho) < 0`` at the vertices then holds on the whole box. The LMIs here
are quadratic in rho only through ``rho_j**2 He(A_j X_j)`` in the (1, 1)
block (``Cz`` may not depend on a parameter of ``X``; ``Bu``, ``Du`` are
constant when ``W`` is scheduled, as in the vertex form). Asking
``He(A_j X_j) >= 0`` exactly (GAC's condition) is infeasible whenever
``A_j`` has low rank (a rank-one ``A_j`` gives an indefinite ``He`` unless
``X_j`` aligns with it), so the condition is relaxed with slacks
``N_j >= 0`` (one per LMI family and parameter): the LMIs are imposed on
``M~(rho) = M(rho) + sum_j (rho_j - c_j)**2 E^T N_j E`` (``c`` the box
centre, ``E`` the (1, 1) block), with ``He(A_j X_j) + N_j >= 0``. Then
``M~ >= M`` everywhere and ``M~`` is multi-convex, so ``M~ < 0`` at the
vertices gives ``M < 0`` on the box. With ``N_j = 0`` it is GAC's
condition; it is never more conservative.

The per-actuator blocks ``[[-gamma_i, w_i(rho)], [*, -X(rho)]] < 0`` and
the H2 output LMI ``[[-Z, Cz X(rho) + Du W(rho)], [*, -X(rho)]] < 0`` are
affine in rho: imposed at the ``2**p`` vertices. ``Z`` stays constant.

The vertex form poses every LMI; the vertex generation
(``formulation="cuts"``, :class:`PdlfCutsBuilder` and
:func:`solve_pdlf_cuts`) poses the bounded-real LMI and the Gramian bound
at a working set of ``(rho, d rho/dt)`` vertices, checks the point at all
of them and adds the violated ones until none is: the same answer, at the
cost of the vertices that bind. ``formulation="auto"`` picks it when the
``(rho, d rho/dt)`` box has more than :data:`AUTO_MAX_PDLF_PAIRS`
vertices. The multiplier form is refused in one line
(:func:`check_pdlf_formulation`).
"""

import hashlib
import logging
import math
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from drake_sparse.common.errors import InvalidArgumentError
from drake_sparse.lmi.algebra import Affine, Layout, block_matrix, sym_basis
from drake_sparse.lmi.cuts import WorkingSet, solve_in_rounds
from drake_sparse.lmi.solve import (
    STRICT,
    Attempt,
    Lmi,
    LmiProblem,
    in_coordinates,
    set_margins,
)
from drake_sparse.model.lpv import AffineLpvModel

__all__ = [
    "AUTO_MAX_PDLF_PAIRS",
    "PDLF_ADD_PER_ROUND",
    "PDLF_MAX_ROUNDS",
    "PdlfCutsBuilder",
    "PdlfLayout",
    "build_pdlf_problem",
    "pair_number",
    "pdlf_vertex_violations",
    "shared_pdlf_working_set",
    "solve_pdlf_cuts",
    "check_pdlf_formulation",
    "pdlf_active",
    "pdlf_pairs",
    "pdlf_parameters",
    "pdlf_program_size",
    "pdlf_solution_data",
]

_log = logging.getLogger(__name__)

#: ``formulation="auto"`` with rate bounds: the vertex form up to this
#: many ``(rho, d rho/dt)`` vertices, the vertex generation beyond.
AUTO_MAX_PDLF_PAIRS = 64

#: Violated (rho, d rho/dt) vertices added per LMI family and oracle
#: round of the vertex generation (the two worst rate vertices of each
#: violated rho vertex, the worst first): a round's solve costs about
#: in proportion to the working set, so fewer, larger rounds are cheaper.
PDLF_ADD_PER_ROUND = 64

#: Oracle rounds per solve before the point is given up as not certified.
PDLF_MAX_ROUNDS = 40

#: The LMI families whose (1, 1) block holds ``He(A X)`` (the quadratic
#: term): each gets its own convexity slacks.
_QUADRATIC = ("performance", "gramian")


def pdlf_parameters(model: AffineLpvModel) -> tuple[int, ...]:
    """The parameters ``j`` with a finite rate bound (``X_j`` free)."""
    nu = model.rate_bounds
    return tuple(int(j) for j in range(model.num_params)
                 if math.isfinite(float(nu[j])))


def pdlf_active(model: AffineLpvModel) -> bool:
    """Whether the model's rate bounds ask for a parameter-dependent X."""
    return bool(pdlf_parameters(model))


def check_pdlf_formulation(model: AffineLpvModel, kind: str) -> None:
    """Refuses a parameter-dependent X in any formulation but the vertex
    form and the vertex generation (``"cuts"``, :class:`PdlfCutsBuilder`),
    and models whose LMIs would not be multi-convex.

    Raises
    ------
    InvalidArgumentError
        In one line naming the formulation or the matrix.
    """
    if not pdlf_active(model):
        return
    if kind not in ("vertices", "cuts"):
        raise InvalidArgumentError(
            f"rate bounds (a parameter-dependent X) support only "
            f"formulation='vertices' or 'cuts', got {kind!r}; omit the "
            "rate bounds (--rate-bound) or use one of those"
        )
    for j in pdlf_parameters(model):
        if np.any(model.Cz[1 + j]):
            raise InvalidArgumentError(
                f"a rate bound on parameter {model.parameter_names[j]!r} "
                "needs Cz independent of it (Cz(rho) X(rho) would add a "
                "rho**2 term off the diagonal, which breaks the "
                "multi-convexity of the vertex check)"
            )


class PdlfLayout(Layout):
    """The vertex form's layout plus ``X_j`` (``j`` in ``xdep``) and the
    convexity slacks ``N_{f, j}`` (family ``f``, parameter ``j`` with
    ``A_j != 0``), appended after the vertex form's entries."""

    def __init__(self, *, xdep: Sequence[int], convex: Sequence[int],
                 families: Sequence[str], rate_scale: Sequence[float] = (),
                 centre: Sequence[float] = (),
                 slack_scale: Sequence[float] = (), **kw: Any) -> None:
        super().__init__(**kw)
        # An exact change of variables (for each j in xdep):
        #     X(rho) = Xc + sum_j ((rho_j - c_j) / s_j) Xhat_j,
        #     X_j = Xhat_j / s_j,  X_0 = Xc - sum_j c_j X_j,
        #     N_j = Nhat_j / q_j,
        # v holding Xc (in the vertex form's X entries), Xhat_j and Nhat_j.
        # It keeps every coefficient of Xhat_j and Nhat_j at most the
        # constant X's: the LMI margin delta = eps max(1, S) is relative to
        # the largest coefficient S (set_margins), and the X_j columns of
        # rho_j X_j (rho_j up to 4.84 on the aeroelastic section), of the
        # rate term nu_j X_j (nu_j = 1e8 in tests) and of the slack term
        # (rho_j - c_j)**2 N_j would otherwise raise S, and with it the
        # X(rho) >= delta I the -X blocks force, above the constant-X
        # design's: X_j = 0 would then not reproduce that design. The
        # builder takes the box centre c, s_j = max(1, h_j, nu_j) and
        # q_j = h_j**2 (1 for h_j = 0), h_j the box's half-range
        # (|rho_j - c_j| <= h_j), so that q_j N_j = Nhat_j is the slack's
        # term at every vertex. Defaults: c = 0, s = q = 1.
        self.rate_scale = dict(zip(xdep, rate_scale, strict=True)) if \
            rate_scale else dict.fromkeys(xdep, 1.0)
        self.centre = dict(zip(xdep, centre, strict=True)) if centre \
            else dict.fromkeys(xdep, 0.0)
        self.slack_scale = dict(zip(convex, slack_scale, strict=True)) if \
            slack_scale else dict.fromkeys(convex, 1.0)
        nsym = self.nx * (self.nx + 1) // 2
        start = self.n
        self.xdep = list(xdep)
        self.sxj = {}
        for j in self.xdep:
            self.sxj[j] = slice(start, start + nsym)
            start += nsym
        self.sn = {}
        for f in families:
            for j in convex:
                self.sn[f, j] = slice(start, start + nsym)
                start += nsym
        self.n = start
        self.EX = sym_basis(self.nx)

    def _sym(self, s: slice, c: float = 1.0) -> Affine:
        coef = np.zeros((self.n, self.nx, self.nx))
        coef[s] = c * self.EX
        return Affine(np.zeros((self.nx, self.nx)), coef)

    def Xj(self, j: int) -> Affine:
        """``X_j`` as an Affine of v."""
        return self._sym(self.sxj[j], 1.0 / self.rate_scale[j])

    def Xr(self, r: np.ndarray) -> Affine:
        """``X(rho) = X_0 + sum_j rho_j X_j``."""
        coef = np.zeros((self.n, self.nx, self.nx))
        coef[self.sx] = self.EX
        for j in self.xdep:
            coef[self.sxj[j]] = ((float(r[j]) - self.centre[j])
                                 / self.rate_scale[j] * self.EX)
        return Affine(np.zeros((self.nx, self.nx)), coef)

    def Xdot(self, rd: np.ndarray) -> Affine:
        """``dX/dt = sum_j (d rho_j/dt) X_j``."""
        coef = np.zeros((self.n, self.nx, self.nx))
        for j in self.xdep:
            coef[self.sxj[j]] = float(rd[j]) / self.rate_scale[j] * self.EX
        return Affine(np.zeros((self.nx, self.nx)), coef)

    def N(self, family: str, j: int) -> Affine:
        """The convexity slack of ``family`` and parameter ``j``."""
        return self._sym(self.sn[family, j], 1.0 / self.slack_scale[j])

    def x_coefficients(self, v: np.ndarray, p: int) -> np.ndarray:
        """``[X_0, ..., X_p]`` at ``v`` (zeros for parameters without
        a rate bound), shape ``(1 + p, nx, nx)``."""
        out = np.zeros((1 + p, self.nx, self.nx))
        out[0] = self._unsym(v[self.sx])
        for j in self.xdep:
            out[1 + j] = self._unsym(v[self.sxj[j]]) / self.rate_scale[j]
            out[0] -= self.centre[j] * out[1 + j]
        return out

    def slacks(self, v: np.ndarray) -> dict[str, list[list[float]]]:
        """The convexity slacks ``{"family j": N}`` at ``v``."""
        return {f"{f} {j}": (self._unsym(v[s])
                             / self.slack_scale[j]).tolist()
                for (f, j), s in self.sn.items()}

    def _unsym(self, entries: np.ndarray) -> np.ndarray:
        M = np.zeros((self.nx, self.nx))
        M[self.iu] = entries
        return M + np.triu(M, 1).T


def _rate_vertices(model, xdep):
    """The vertices of the rate box ``[-nu_j, nu_j]`` (``j`` in ``xdep``;
    zero rate for the others), one row per vertex."""
    p = model.num_params
    nu = model.rate_bounds
    free = [j for j in xdep if nu[j] > 0]
    rows = []
    for k in range(2 ** len(free)):
        rd = np.zeros(p)
        for b, j in enumerate(free):
            rd[j] = nu[j] if (k >> b) & 1 else -nu[j]
        rows.append(rd)
    return np.array(rows).reshape(-1, p)


def _convex_params(model, xdep):
    """Parameters of X whose A_j is non-zero (a rho_j**2 He(A_j X_j) term)."""
    return [j for j in xdep if np.any(model.A[1 + j])]


def pdlf_pairs(model: AffineLpvModel) -> int:
    """The number of vertices of the ``(rho, d rho/dt)`` box (rates with
    a positive finite bound only).

    Examples
    --------
    >>> import numpy as np
    >>> from drake_sparse.wing.lpv import wing_lpv_model
    >>> m = wing_lpv_model(max_angle=0.5)
    >>> pdlf_pairs(m.with_scheduling(rate_bounds=[1.0] * 5))
    1024
    """
    return 2 ** model.num_params * _rate_vertices(
        model, pdlf_parameters(model)).shape[0]


def pdlf_program_size(
    model: AffineLpvModel, *, norm: str, selected: Sequence[int], pw: int,
    minimise_gamma0: bool = False,
) -> tuple[int, list[tuple[int, int]]]:
    """``(n, blocks)`` of :func:`build_pdlf_problem`'s program, as
    :func:`~drake_sparse.lmi.vertex.vertex_program_size` gives them."""
    nx, nz, nw = model.nx, model.nz, model.nw
    ns = len(selected)
    xdep = pdlf_parameters(model)
    convex = _convex_params(model, xdep)
    nsym = nx * (nx + 1) // 2
    fam = 2 if norm == "hinf" else 1
    n = (nsym * (1 + len(xdep) + fam * len(convex)) + (1 + pw) * ns * nx
         + ns + (nz * (nz + 1) // 2 if norm == "h2" else 0)
         + int(minimise_gamma0 and norm == "hinf"))
    nv = 2 ** model.num_params
    nr = 2 ** sum(1 for j in xdep if model.rate_bounds[j] > 0)
    # Every LMI counted twice: the dense coefficient stacks here and the
    # MathematicalProgram's own copy (with all n variables used, as X_j
    # and the slacks enter every rate vertex). Measured on the 5-bar wing
    # with all five rates bounded: past 14 GiB while building, where one
    # count estimated 6.6 GiB.
    blocks = [(nx + nw, 2 * nv * nr), (1 + nx, 2 * ns * nv),
              (nx, 4 * fam * len(convex))]
    if norm == "hinf":
        blocks.append((nx + nw + nz, 2 * nv * nr))
    else:
        blocks.append((nz + nx, 2 * nv))
    return n, blocks


def _pdlf_layout(model, *, norm, selected, pw, minimise_gamma0):
    """The PdlfLayout of the model's problem (scalings of the module
    docstring's change of variables)."""
    nx, nu, nz = model.nx, model.nu, model.nz
    xdep = pdlf_parameters(model)
    convex = _convex_params(model, xdep)
    families = _QUADRATIC if norm == "hinf" else ("gramian",)
    centre = 0.5 * (model.rho_lower + model.rho_upper)
    half = 0.5 * (model.rho_upper - model.rho_lower)
    return PdlfLayout(
        xdep=xdep, convex=convex, families=families,
        rate_scale=[max(1.0, float(half[j]), float(model.rate_bounds[j]))
                    for j in xdep],
        centre=[float(centre[j]) for j in xdep],
        slack_scale=[float(half[j]) ** 2 if half[j] > 0 else 1.0
                     for j in convex],
        nx=nx, nu=nu, nz=nz, selected=selected, pw=pw,
        with_z=(norm == "h2"), with_g=minimise_gamma0 and norm == "hinf",
        gram=False)


def _quadratic_lmi(lay, m, r, rd, family, *, norm, gamma0, with_g):
    """The LMI ``family`` (``"performance"``: the bounded-real LMI;
    ``"gramian"``: the Gramian bound, Schur form) at ``(rho, d rho/dt) =
    (r, rd)``, with the rate term and the convexity slacks, as an Affine
    of v."""
    n = lay.n
    nx, nw, nz = lay.nx, m.Bw.shape[1], m.Cz.shape[0]
    X = lay.Xr(r)
    W = lay.W(r)
    B11 = (X.lmul(m.A) + W.lmul(m.Bu)).he() + (-lay.Xdot(rd))
    centre = lay.centre
    for (f, j) in lay.sn:
        if f == family:
            B11 = B11 + _scale(lay.N(f, j), (r[j] - centre[j]) ** 2)
    if family == "gramian":
        # He(A X + Bu W) - dX/dt + Bw Bw^T < 0 (X(rho) above the frozen
        # controllability Gramian).
        return block_matrix([[B11], [Affine.constant(m.Bw.T, n),
                                     Affine.constant(-np.eye(nw), n)]], n)
    F = X.lmul(m.Cz) + W.lmul(m.Du)
    if with_g:
        G_w = lay.scaled_identity(lay.ig, nw, -1.0)
        G_z = lay.scaled_identity(lay.ig, nz, -1.0)
    else:
        G_w = Affine.constant(-gamma0 * np.eye(nw), n)
        G_z = Affine.constant(-gamma0 * np.eye(nz), n)
    del nx
    return block_matrix([[B11], [Affine.constant(m.Bw.T, n), G_w],
                         [F, Affine.constant(m.Dw, n), G_z]], n)


_LMI_NAMES = {"performance": "bounded-real LMI", "gramian": "Gramian bound"}


def pair_number(k: int, q: int, p: int) -> int:
    """The number of the ``(rho, d rho/dt)`` vertex: ``rho`` vertex ``k``
    (bit ``j`` set: ``rho_j`` at its upper end) and rate vertex ``q`` (bit
    ``b`` set: the ``b``-th bounded rate at ``+nu``), ``k + (q << p)``.

    Examples
    --------
    >>> pair_number(3, 2, 5), divmod(pair_number(3, 2, 5), 2**5)
    (67, (2, 3))
    """
    return int(k) + (int(q) << int(p))


def build_pdlf_problem(
    model: AffineLpvModel, *, norm: str, gamma0: float, gamma_ub: float,
    alpha: np.ndarray, selected: Sequence[int], pw: int, eps: float,
    minimise_gamma0: bool = False,
    pairs: Mapping[str, Sequence[int]] | None = None,
    scale: float | None = None, **_: Any,
) -> LmiProblem:
    """Theorems 1 or 2 with ``X(rho)`` at the vertices of the ``(rho,
    d rho/dt)`` box, with the multi-convexity slacks (module docstring).

    The arguments are those of
    :func:`~drake_sparse.lmi.vertex.build_vertex_problem` (the exact
    reductions do not apply: every LMI is posed in full); the rate bounds
    are the model's. ``pairs`` (the vertex generation,
    :class:`PdlfCutsBuilder`) holds the bounded-real LMI
    (``"performance"``) and the Gramian bound (``"gramian"``) only at
    those ``(rho, d rho/dt)`` vertices (:func:`pair_number`; default all),
    and ``scale`` is then the full problem's largest LMI entry, so that
    the margin is the vertex form's. Returns an
    :class:`~drake_sparse.lmi.solve.LmiProblem` whose ``extra["pdlf"]`` is
    True.
    """
    check_pdlf_formulation(model, "cuts" if pairs is not None
                           else "vertices")
    xdep = pdlf_parameters(model)
    convex = _convex_params(model, xdep)
    families = _QUADRATIC if norm == "hinf" else ("gramian",)
    with_g = minimise_gamma0 and norm == "hinf"
    lay = _pdlf_layout(model, norm=norm, selected=selected, pw=pw,
                       minimise_gamma0=minimise_gamma0)
    n = lay.n
    p = model.num_params
    rates = _rate_vertices(model, xdep)
    verts = model.vertices()
    if pairs is None:
        pairs = {f: [pair_number(k, q, p) for k in range(len(verts))
                     for q in range(rates.shape[0])] for f in families}
    lmis: list[Lmi] = []
    linear: list[tuple[str, np.ndarray, float]] = []
    frozen = [model.evaluate(r) for r in verts]
    for f in families:
        for c in sorted(pairs[f]):
            q, k = divmod(int(c), 1 << p)
            tag = f" at vertex {k}" + (f", rate vertex {q}"
                                       if rates.shape[0] > 1 else "")
            lmis.append(Lmi(_LMI_NAMES[f] + tag, _quadratic_lmi(
                lay, frozen[k], verts[k], rates[q], f, norm=norm,
                gamma0=gamma0, with_g=with_g), 0.0))
    for k, r in enumerate(verts):
        m = frozen[k]
        X = lay.Xr(r)
        tag = f" at vertex {k}"
        if norm == "h2":
            F = X.lmul(m.Cz) + lay.W(r).lmul(m.Du)
            M = block_matrix([[-lay.Z()], [F.T, -X]], n)
            lmis.append(Lmi("H2 output LMI" + tag, M, 0.0))
        for s_, a in enumerate(selected):
            gam = lay.scalar(lay.sgam.start + s_)
            P = block_matrix([[-gam], [lay.row_W(r, s_).T, -X]], n)
            lmis.append(Lmi(f"actuator {a} LMI" + tag, P, 0.0))
    convexity: list[Lmi] = []
    for f in families:
        for j in convex:
            # q_j (He(A_j X_j) + N_j) >= 0 and q_j N_j >= 0 (q_j N_j is
            # what the slack adds at a vertex, (rho_j - c_j)**2 = h_j**2).
            qj = lay.slack_scale[j]
            Nj = lay.N(f, j)
            Q = _scale(lay.Xj(j).lmul(model.A[1 + j]).he() + Nj, qj)
            convexity.append(Lmi(f"multi-convexity {f} {j}", -Q, 0.0))
            convexity.append(Lmi(f"convexity slack {f} {j} >= 0",
                                 _scale(Nj, -qj), 0.0))
    lmis += convexity
    if not selected and norm == "hinf":
        for k, r in enumerate(verts):
            lmis.append(Lmi(f"X(rho) > 0 at vertex {k}", -lay.Xr(r), 0.0))
    cost, trace = lay.objective(norm=norm, gamma0=gamma0, alpha=alpha,
                                selected=selected,
                                minimise_gamma0=minimise_gamma0)
    margins = set_margins(lmis, linear + trace, eps)
    if scale is not None:
        # The vertex generation: the full problem's margin (not that of
        # the LMIs of the working set), so that the answer is the vertex
        # form's.
        delta = max([eps * max(1.0, float(scale))]
                    + [lmi.delta for lmi in lmis if lmi.imposed])
        for lmi in lmis:
            lmi.delta = delta if lmi.imposed else 0.0
        margins = [(nm, a, b, delta) for nm, a, b, _ in margins]
    # The convexity conditions are non-strict in the theory (GAC 1996,
    # Lemma 3.1; N_j >= 0). With the LMIs' margin delta on them, X_j = 0
    # would need q_j N_j >= delta I, adding delta I per parameter to every
    # vertex LMI, and the constant-X design (margin delta) would not be
    # feasible here (a minimum gamma0 above the constant X's on the
    # aeroelastic section, docs/study.md). Their margin is therefore
    # delta / (10 |convex|): strict, and together at most a tenth of delta
    # in the vertex LMIs.
    for lmi in convexity:
        lmi.delta /= 10.0 * len(convex)
    return LmiProblem(layout=lay, lmis=lmis, linear=margins, cost=cost,
                      gamma_ub=gamma_ub,
                      formulation="vertices" if scale is None else "cuts",
                      extra={"pdlf": True, "model": model, "norm": norm,
                             "gamma0": gamma0, "with_g": with_g})


def _scale(M: Affine, c: float) -> Affine:
    return Affine(c * M.const, c * M.coef)


def pdlf_solution_data(problem: LmiProblem, v: np.ndarray, scaling: float,
                       model: AffineLpvModel) -> dict[str, Any]:
    """What a parameter-dependent solution adds, in the model's own
    coordinates: ``X_coeffs`` (``[X_0, ..., X_p]``), ``rate_bounds`` and
    the convexity slacks (``slacks``, scaled like ``X``)."""
    lay = problem.layout
    assert isinstance(lay, PdlfLayout)
    t2 = scaling * scaling
    return {
        "X_coeffs": t2 * lay.x_coefficients(v, model.num_params),
        "rate_bounds": np.array(model.rate_bounds, dtype=float),
        "slacks": {k: (t2 * np.asarray(N)).tolist()
                   for k, N in lay.slacks(v).items()},
    }


# ---------------------------------------------------------------------------
# The vertex generation of the parameter-dependent conditions.
#
# The bounded-real LMI and the Gramian bound hold at 2**p * 2**k vertices
# of the (rho, d rho/dt) box (k bounded rates): 2,048 LMI blocks on the
# 5-bar wing with every rate bounded, refused by the memory guard. Most of
# them never bind. As the constant-X vertex generation
# (drake_sparse.lmi.cuts), the program holds them at a working set of
# (rho, d rho/dt) vertices only, an oracle evaluates them at the returned
# point at every vertex of the (rho, d rho/dt) box (numpy: the rate term
# -sum_j (d rho_j/dt) X_j changes only the (1, 1) block, so each rho
# vertex's LMI is formed once and shifted per rate vertex), adds the most
# violated and solves again, until none is violated. The relaxation's
# optimum is then feasible for every vertex, so it is the vertex form's;
# the margin is the full problem's (scale=), so the two programs are the
# same where the working set is complete. The affine LMIs (per actuator,
# H2 output), the multi-convexity conditions and X(rho) > 0 are posed at
# all rho vertices as in the vertex form.


def _value(M: Affine, v: np.ndarray) -> np.ndarray:
    return M.const + np.tensordot(v, M.coef, axes=1)


def _quadratic_scale(model, lay, *, norm, gamma0, with_g):
    """The largest ``|entry|`` of the bounded-real LMI and Gramian bound
    over every ``(rho, d rho/dt)`` vertex: each coefficient of ``X_j``
    depends on ``d rho_j/dt`` alone and the constants on none, so the rate
    vertices "all at ``-nu``" and "all at ``+nu``" attain it."""
    xdep = pdlf_parameters(model)
    rates = _rate_vertices(model, xdep)
    families = _QUADRATIC if norm == "hinf" else ("gramian",)
    best = 1.0
    for r in model.vertices():
        m = model.evaluate(r)
        for q in {0, rates.shape[0] - 1}:
            for f in families:
                M = _quadratic_lmi(lay, m, r, rates[q], f, norm=norm,
                                   gamma0=gamma0, with_g=with_g)
                best = max(best, float(np.max(np.abs(M.const))),
                           float(np.max(np.abs(M.coef))))
    return best


def pdlf_vertex_violations(
    problem: LmiProblem, v: np.ndarray,
) -> dict[str, list[tuple[float, int]]]:
    """The bounded-real LMI and the Gramian bound of ``problem`` at ``v``
    at every ``(rho, d rho/dt)`` vertex: ``{family: [(max eigenvalue,
    pair), ...]}`` of the violated ones (largest first, the two worst
    rate vertices of each rho vertex only; :func:`pair_number`).

    An LMI counts as violated unless its largest eigenvalue is below
    ``-1e-12 max(1, max |M|)``, the numpy check of
    :mod:`drake_sparse.lmi.solve`.
    """
    lay = problem.layout
    assert isinstance(lay, PdlfLayout)
    model = problem.extra["model"]
    norm, gamma0 = problem.extra["norm"], problem.extra["gamma0"]
    p = model.num_params
    rates = _rate_vertices(model, pdlf_parameters(model))
    Xj = {j: _value(lay.Xj(j), v) for j in lay.xdep}
    Xd = np.zeros((rates.shape[0], lay.nx, lay.nx))
    for j in lay.xdep:
        Xd += rates[:, j, None, None] * Xj[j]
    N = {key: _value(lay.N(*key), v) for key in lay.sn}
    g = float(v[lay.ig]) if problem.extra["with_g"] else gamma0
    families = _QUADRATIC if norm == "hinf" else ("gramian",)
    found: dict[str, list[tuple[float, int]]] = {f: [] for f in families}
    nx = lay.nx
    for k, r in enumerate(model.vertices()):
        m = model.evaluate(r)
        X = _value(lay.Xr(r), v)
        W = _value(lay.W(r), v)
        H = m.A @ X + m.Bu @ W
        H = H + H.T
        nw, nz = m.Bw.shape[1], m.Cz.shape[0]
        for f in families:
            B11 = H.copy()
            for (ff, j), Nj in N.items():
                if ff == f:
                    B11 += (r[j] - lay.centre[j]) ** 2 * Nj
            if f == "gramian":
                M0 = np.block([[B11, m.Bw], [m.Bw.T, -np.eye(nw)]])
            else:
                F = m.Cz @ X + m.Du @ W
                M0 = np.block([[B11, m.Bw, F.T],
                               [m.Bw.T, -g * np.eye(nw), m.Dw.T],
                               [F, m.Dw, -g * np.eye(nz)]])
            Ms = np.repeat(M0[None], rates.shape[0], axis=0)
            Ms[:, :nx, :nx] -= Xd
            Ms = 0.5 * (Ms + Ms.transpose(0, 2, 1))
            lam = np.linalg.eigvalsh(Ms)[:, -1]
            tol = STRICT * np.maximum(1.0, np.max(np.abs(Ms), axis=(1, 2)))
            bad = np.flatnonzero(~(lam < -tol))
            for q in bad[np.argsort(-lam[bad])][:2]:
                found[f].append((float(lam[q]), pair_number(k, int(q), p)))
    return {f: sorted(w, reverse=True) for f, w in found.items() if w}


_SHARED: dict[str, WorkingSet] = {}
_SHARED_MAX = 16


def shared_pdlf_working_set(model: AffineLpvModel, norm: str,
                            pw: int) -> WorkingSet:
    """The working set of ``(rho, d rho/dt)`` vertices shared by every
    vertex-generation solve of this model (with its rate bounds), norm and
    controller class in this process (the last few kept).

    Parameters
    ----------
    model : AffineLpvModel
    norm : {"hinf", "h2"}
    pw : int
        The number of scheduled parameters of W (0: a constant gain).

    Returns
    -------
    WorkingSet
        Over ``p + k`` bits (:func:`pair_number`), keys ``"performance"``
        and ``"gramian"``.
    """
    h = hashlib.sha1()
    for name in ("A", "Bu", "Bw", "Cz", "Du", "Dw", "rho_lower",
                 "rho_upper", "rate_bounds"):
        h.update(np.ascontiguousarray(getattr(model, name),
                                      dtype=float).tobytes())
    h.update(f"{norm} {int(pw)}".encode())
    key = h.hexdigest()
    ws = _SHARED.get(key)
    if ws is None:
        if len(_SHARED) >= _SHARED_MAX:
            _SHARED.pop(next(iter(_SHARED)))
        k = _rate_vertices(model, pdlf_parameters(model)).shape[0]
        ws = _SHARED[key] = WorkingSet(model.num_params
                                       + int(round(math.log2(k))))
    return ws


class PdlfCutsBuilder:
    """``build(t, eps)``: the parameter-dependent problem on the working
    set's ``(rho, d rho/dt)`` vertices (the LmiBuilder protocol of
    :mod:`drake_sparse.lmi.formulations`), solved by
    :func:`solve_pdlf_cuts`.

    Parameters
    ----------
    model : AffineLpvModel
        With at least one finite rate bound.
    working_set : WorkingSet, optional
        Over ``p + k`` bits (:func:`pair_number`); default (and for any
        other) :func:`shared_pdlf_working_set`.
    **kw
        The arguments of :func:`build_pdlf_problem` but ``eps``.
    """

    factors = None

    def __init__(self, model: AffineLpvModel, *,
                 working_set: WorkingSet | None = None, **kw: Any) -> None:
        check_pdlf_formulation(model, "cuts")
        self.model = model
        self.kw = kw
        self.families = _QUADRATIC if kw["norm"] == "hinf" else ("gramian",)
        bits = model.num_params + int(round(math.log2(
            pdlf_pairs(model) // 2 ** model.num_params)))
        # (A constant-X working set, numbered over rho alone, does not
        # fit.)
        self.working_set = working_set if (
            working_set is not None and working_set.p == bits) else \
            shared_pdlf_working_set(model, kw["norm"], kw["pw"])
        self._scale: dict[float, float] = {}

    def pairs(self) -> dict[str, list[int]]:
        """The working set of each family."""
        return {f: self.working_set.of(f) for f in self.families}

    def __call__(self, t: float, eps: float) -> LmiProblem:
        model = in_coordinates(self.model, t)
        kw = self.kw
        if t not in self._scale:
            lay = _pdlf_layout(model, norm=kw["norm"],
                               selected=kw["selected"], pw=kw["pw"],
                               minimise_gamma0=kw.get("minimise_gamma0",
                                                      False))
            self._scale[t] = _quadratic_scale(
                model, lay, norm=kw["norm"], gamma0=kw["gamma0"],
                with_g=lay.ig is not None)
        return build_pdlf_problem(model, eps=eps, pairs=self.pairs(),
                                  scale=self._scale[t], **kw)


def solve_pdlf_cuts(build: PdlfCutsBuilder, name: str, options: Any,
                    on_failure: Callable[[], object] | None = None,
                    retries: bool = True,
                    progress: Callable[[str], Any] | None = None,
                    ) -> Attempt:
    """Solves on the working set, adds violated ``(rho, d rho/dt)``
    vertices, repeats (as :func:`drake_sparse.lmi.cuts.solve_cuts`).

    Returns the first attempt whose point holds at every vertex of the
    ``(rho, d rho/dt)`` box (:func:`pdlf_vertex_violations`), else a
    failed attempt: a point that holds only on the working set is never
    returned as good.

    Parameters
    ----------
    build : PdlfCutsBuilder
    name : str
        The solver.
    options : pydrake.solvers.SolverOptions
    on_failure : callable, optional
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
        assert att.v is not None
        t0 = time.perf_counter()
        found = pdlf_vertex_violations(att.problem, att.v)
        dt = time.perf_counter() - t0
        ws.scans += 1
        ws.oracle_time += dt
        added = 0
        for f, worst in found.items():
            added += ws.add(f, [c for _, c in worst[:PDLF_ADD_PER_ROUND]])
        sizes = ", ".join(f"{f} {len(ws.of(f))}" for f in build.families)
        say(f"[pdlf cuts] round {rnd}: working set {sizes} of "
            f"2**{ws.p}; solve {att.solver_time:.2f} s; violated: "
            + (", ".join(f"{f} ({len(w)})" for f, w in found.items())
               or "none")
            + f"; {added} added, oracle {dt:.2f} s")
        if not found:
            att.status += (f" (pdlf cuts: {rnd + 1} rounds, working set "
                           f"{sizes} of 2**{ws.p} (rho, d rho/dt) "
                           "vertices)")
            return []
        ws.rounds += 1
        if not added:
            return [
                "pdlf cuts: violated vertices already in the working set"
            ] + [f"{_LMI_NAMES[f]} violated at (rho, d rho/dt) vertex "
                 f"{w[0][1]} ({w[0][0]:.3g})" for f, w in found.items()]
        return None

    return solve_in_rounds(build, name, options, scan=scan,
                           max_rounds=PDLF_MAX_ROUNDS, label="pdlf cuts",
                           on_failure=on_failure, retries=retries)
