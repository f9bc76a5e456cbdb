"""The vertex formulation: Theorems 1 and 2 imposed at the 2**p vertices.

Decision variables: a common symmetric ``X > 0`` (one quadratic Lyapunov
function for the whole box), ``W(rho) = W0 + sum_j rho_j W_j`` (scheduled) or
a constant ``W`` (robust), ``gamma_i`` for the selected actuators only, for
H2 a symmetric ``Z`` (``nz x nz``), and for a scheduled ``W`` one small
symmetric ``G_a`` per selected actuator (below). Rows of ``W`` for
unselected actuators are exactly zero and are not variables.

Every LMI is affine in ``rho`` (``X`` is constant), so it is imposed at the
``2**p`` vertices of the box. A scheduled ``W(rho)`` therefore needs ``Bu``
and ``Du`` independent of ``rho`` (else ``Bu(rho) W(rho)`` is quadratic in
``rho``). The size grows as ``2**p``; :mod:`drake_sparse.lmi.multiplier` is
the polynomial alternative.

The LMIs are added with ``AddLinearMatrixInequalityConstraint`` and constant
coefficient matrices assembled here (no slack matrices). Exact reductions
(:class:`~drake_sparse.lmi.solve.Reductions`), each proved next to its code:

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
  (several times faster on the wing with ``u`` in ``z``; the figures are
  in docs/performance.md, "Figures behind the code's choices").
"""

from collections.abc import Sequence

import numpy as np

from drake_sparse.lmi.algebra import (
    Affine,
    Layout,
    block_matrix,
    submatrix,
    take_rows,
)
from drake_sparse.lmi.solve import Lmi, LmiProblem, Reductions, set_margins
from drake_sparse.model.lpv import AffineLpvModel

_ALL = Reductions()


def _vertex_list(model):
    """Vertices at which the LMIs are imposed (one if nothing varies)."""
    if model.is_lti:
        return model.rho_lower.reshape(1, -1)
    return model.vertices()


def _flags(model, *, norm, gamma0, pw, minimise_gamma0, reductions):
    """Which blocks vary over the box and which reductions apply: shared by
    :func:`build_vertex_problem` and :func:`vertex_program_size`, so the
    size estimate counts the LMIs the builder makes."""
    red = reductions
    dep = model.depends_on_parameter
    # Which blocks vary over the box (the others are imposed once).
    varies_bw = dep("Bw") or dep("Dw")
    eliminated = (red.eliminate_w and norm == "hinf" and not varies_bw
                  and not minimise_gamma0)
    # z rows without u (Du = 0 and Cz constant over the box), and the rest.
    no_u = ~np.any(model.Du != 0, axis=(0, 2)) & ~np.any(model.Cz[1:] != 0,
                                                         axis=(0, 2))
    return dict(
        varies_he=pw > 0 or dep("A") or dep("Bu"),
        varies_f=dep("Cz") or dep("Du") or (pw > 0 and np.any(model.Du)),
        varies_bw=varies_bw,
        bw_const=not dep("Bw"),
        eliminated=eliminated,
        # With gamma0 <= 1 the Gramian bound is implied by the (1, 1) block
        # of the eliminated bounded-real LMI: He + Bw Bw^T/gamma0 <= -delta
        # I and Bw Bw^T/gamma0 >= Bw Bw^T.
        gramian_implied=red.drop_implied and eliminated and gamma0 <= 1.0,
        s0=np.flatnonzero(no_u), s1=np.flatnonzero(~no_u),
    )


def vertex_program_size(
    model: AffineLpvModel, *, norm: str, gamma0: float,
    selected: Sequence[int], pw: int, minimise_gamma0: bool = False,
    reductions: Reductions = _ALL,
) -> tuple[int, list[tuple[int, int]]]:
    """The size of :func:`build_vertex_problem`'s program, without
    building it (nor listing the vertices).

    Parameters
    ----------
    model : AffineLpvModel
    norm : {"hinf", "h2"}
    gamma0 : float
    selected : list of int
        The actuators with variables.
    pw : int
        The parameters of ``W`` (0: constant).
    minimise_gamma0 : bool, optional
    reductions : Reductions, optional

    Returns
    -------
    tuple
        ``(n, blocks)``: the length of the decision vector and a list of
        ``(size, count)``, ``count`` LMIs of ``size`` rows (every LMI the
        builder keeps, imposed or only checked).
    """
    nx, nz, nw = model.nx, model.nz, model.nw
    ns = len(selected)
    red = reductions
    gram = red.gram and pw > 0
    with_z, with_g = norm == "h2", minimise_gamma0 and norm == "hinf"
    n = (nx * (nx + 1) // 2 + (1 + pw) * ns * nx + ns
         + (nz * (nz + 1) // 2 if with_z else 0)
         + (ns * (pw + 1) * (pw + 2) // 2 if gram else 0) + int(with_g))
    fl = _flags(model, norm=norm, gamma0=gamma0, pw=pw,
                minimise_gamma0=minimise_gamma0, reductions=red)
    nv = 1 if model.is_lti else 2**model.num_params

    def times(varies):
        return nv if varies else 1

    blocks = []
    if norm == "hinf":
        size = nx + nz if fl["eliminated"] else nx + nw + nz
        blocks.append((size, times(fl["varies_he"] or fl["varies_f"]
                                   or fl["varies_bw"])))
    if norm == "h2":
        split = red.h2_congruence and fl["s0"].size
        blocks.append((nz + nx, times(fl["varies_f"]) * (2 if split else 1)))
    blocks.append((nx if fl["bw_const"] else nx + nw,
                   times(fl["varies_he"] or model.depends_on_parameter("Bw"))))
    blocks.append((1 + nx, ns * (nv if pw else 1)))
    if gram:
        blocks.append((pw + 1 + nx, ns))
    if (not selected and norm == "hinf") or not red.drop_implied:
        blocks.append((nx, 1))
    return n, blocks


def build_vertex_problem(
    model: AffineLpvModel, *, norm: str, gamma0: float, gamma_ub: float,
    alpha: np.ndarray, selected: Sequence[int], pw: int, eps: float,
    minimise_gamma0: bool = False, reductions: Reductions = _ALL,
) -> LmiProblem:
    """Poses Theorem 1 or 2 (or the minimum-gamma0 problem) at the vertices.

    ``alpha`` are the weights of the ``selected`` actuators, ``pw`` the
    number of parameters of ``W`` (0: constant ``W``), ``eps`` the relative
    margin. Returns an :class:`~drake_sparse.lmi.solve.LmiProblem`.
    """
    nx, nu, nz, nw = model.nx, model.nu, model.nz, model.nw
    red = reductions
    gram = red.gram and pw > 0
    lay = Layout(nx=nx, nu=nu, nz=nz, selected=selected, pw=pw,
                  with_z=(norm == "h2"), with_g=minimise_gamma0 and
                  norm == "hinf", gram=gram)
    n = lay.n
    dep = model.depends_on_parameter
    fl = _flags(model, norm=norm, gamma0=gamma0, pw=pw,
                minimise_gamma0=minimise_gamma0, reductions=red)
    varies_he, varies_f = fl["varies_he"], fl["varies_f"]
    varies_bw, bw_const = fl["varies_bw"], fl["bw_const"]
    eliminated, gramian_implied = fl["eliminated"], fl["gramian_implied"]
    s0, s1 = fl["s0"], fl["s1"]
    X = lay.X()
    lmis = []
    # (name, a, b): a . v <= b - delta, delta from set_margins
    linear: list[tuple[str, np.ndarray, float]] = []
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
                B11 = HE + Affine.constant(Bw @ Bw.T / g, n)
                B21 = F + Affine.constant(Dw @ Bw.T / g, n)
                B22 = Affine.constant(-g * np.eye(nz) + Dw @ Dw.T / g, n)
                M = block_matrix([[B11], [B21, B22]], n)
            else:
                # Theorem 1 as written: affine in gamma0 (a variable when
                # minimising it) and in a rho-dependent Bw, Dw.
                if minimise_gamma0:
                    G_w = lay.scaled_identity(lay.ig, nw, -1.0)
                    G_z = lay.scaled_identity(lay.ig, nz, -1.0)
                else:
                    G_w = Affine.constant(-gamma0 * np.eye(nw), n)
                    G_z = Affine.constant(-gamma0 * np.eye(nz), n)
                M = block_matrix(
                    [
                        [HE],
                        [Affine.constant(m.Bw.T, n), G_w],
                        [F, Affine.constant(m.Dw, n), G_z],
                    ],
                    n,
                )
            lmis.append(Lmi("bounded-real LMI" + tag, M, 0.0))
        if norm == "h2" and (first or varies_f):
            # Theorem 2: [[-Z, Cz X + Du W], [*, -X]] < 0 (row form: Z is
            # nz x nz and Z > F X^-1 F^T, so tr(Z) bounds the H2 norm).
            M = block_matrix([[-lay.Z()], [F.T, -X]], n)
            if red.h2_congruence and s0.size:
                lmis.append(Lmi("H2 output LMI" + tag, M, 0.0,
                                 imposed=False))
                # Rows z0 = C0 x with no u (Du = 0, C0 constant) and the
                # others z1, F = [C0 X; F1]: the congruence z0 <- z0 + C0 x
                # turns it into the equivalent
                #   [[-Z00 + C0 X C0^T, -Z01 + C0 F1^T, 0],
                #    [*, -Z11, F1], [0, F1^T, -X]] < 0,
                # whose zero (z0, x) block splits it into two cliques.
                Z = lay.Z()
                C0 = m.Cz[s0]
                F1 = take_rows(F, s1)
                B00 = -submatrix(Z, s0, s0) + X.lmul(C0).rmul(C0.T)
                B10 = -submatrix(Z, s1, s0) + F1.rmul(C0.T)
                M = block_matrix([[B00], [B10, -submatrix(Z, s1, s1)],
                            [None, F1.T, -X]], n)
            lmis.append(Lmi("H2 output LMI" + tag, M, 0.0))
        if first or varies_he or dep("Bw"):
            # Gramian bound He(A X + Bu W) + Bw Bw^T < 0: X is above the
            # controllability Gramian, so gamma_i bounds ||G_{w->u_i}||^2.
            if bw_const:
                G = HE + Affine.constant(m.Bw @ m.Bw.T, n)
            else:
                # Schur form, affine in a rho-dependent Bw.
                G = block_matrix([[HE], [Affine.constant(m.Bw.T, n),
                                   Affine.constant(-np.eye(nw), n)]], n)
            lmis.append(Lmi("Gramian bound" + tag, G, 0.0,
                             imposed=not gramian_implied))
        for s_, a in enumerate(selected):
            # Per-actuator blocks [[-gamma_i, row_i(W(rho))], [*, -X]] < 0.
            # rho enters only through a scheduled W; then they are implied
            # by the Gram form below and only checked.
            if not (first or pw):
                continue
            gam = lay.scalar(lay.sgam.start + s_)
            P = block_matrix([[-gam], [lay.row_W(r, s_).T, -X]], n)
            if gram:
                lmis.append(Lmi(f"actuator {a} LMI" + tag, P, 0.0,
                                 imposed=False))
                # r^T G_a r <= gamma_a - delta, r = [1; rho] (linear).
                rr = np.concatenate([[1.0], r[:pw]])
                row = np.zeros(n)
                start = lay.sh.start + s_ * lay.ng
                assert lay.EG is not None  # (gram)
                row[start:start + lay.ng] = np.einsum(
                    "i,kij,j->k", rr, lay.EG, rr)
                row[lay.sgam.start + s_] = -1.0
                linear.append((f"actuator {a} Gram bound" + tag, row, 0.0))
            else:
                where = tag if pw else ""
                lmis.append(Lmi(f"actuator {a} LMI" + where, P, 0.0))
    if gram:
        # Scheduled W: with w_a(rho) = r^T What_a, What_a = [w_a0; ...;
        # w_ap] and r = [1; rho], the 2**p per-actuator blocks are replaced
        # by one LMI [[-G_a, What_a], [*, -X]] < 0 (G_a > What_a X^-1
        # What_a^T) and 2**p linear r^T G_a r < gamma_a. Exact: the new
        # constraints give w_a X^-1 w_a^T <= r^T G_a r < gamma_a, and from
        # the old ones G_a = What_a X^-1 What_a^T + e I works for a small
        # e > 0.
        for s_, a in enumerate(selected):
            P = block_matrix([[-lay.G(s_)], [lay.W_rows(s_).T, -X]], n)
            lmis.append(Lmi(f"actuator {a} Gram LMI", P, 0.0))
    if (not selected and norm == "hinf") or not red.drop_implied:
        # X > 0 is otherwise implied by the -X block of the per-actuator
        # (and H2 output) LMIs.
        lmis.append(Lmi("X > 0", -X, 0.0))
    cost, trace = lay.objective(norm=norm, gamma0=gamma0, alpha=alpha,
                                selected=selected,
                                minimise_gamma0=minimise_gamma0)
    margins = set_margins(lmis, linear + trace, eps)
    return LmiProblem(layout=lay, lmis=lmis, linear=margins, cost=cost,
                      gamma_ub=gamma_ub, formulation="vertices")
