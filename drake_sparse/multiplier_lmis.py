"""The multiplier formulation: polynomial in the number of parameters p.

The vertex form (:mod:`drake_sparse.vertex_lmis`) imposes every LMI at the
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
price in conservatism, measured in README "Formulations");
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

import numpy as np

from drake_sparse.lmi_algebra import _Affine, _block, _sym_basis
from drake_sparse.lmi_solve import LmiProblem, Reductions, _Lmi, _set_margins
from drake_sparse.multiplier_layout import _MultiplierLayout, _Terms

# The factors live in parameter_factors; formulations and synthesis import
# them from here.
from drake_sparse.parameter_factors import (  # noqa: F401
    ParameterFactor,
    check_factors,
    parameter_factors,
    scaled_factors,
)

__all__ = ["ParameterFactor", "parameter_factors"]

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
                                           _sym_basis(m), C)
        side.append((_Affine(math.sqrt(d[t.j]) * Y.const,
                             math.sqrt(d[t.j]) * Y.coef), lay.S(k)))
    rows = [[top]]
    for i, (Y, S) in enumerate(side):
        rows.append([Y.T] + [None] * i + [-S])
    return _Lmi(name, _block(rows, n), 0.0)


def multiplier_program_size(model, *, norm, gamma0, selected, scheduled,
                            factors=None, minimise_gamma0=False,
                            reductions=_ALL):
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
        :func:`~drake_sparse.vertex_lmis.vertex_program_size`).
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


def build_multiplier_problem(model, *, norm, gamma0, gamma_ub, alpha,
                             selected, scheduled, eps, factors,
                             minimise_gamma0=False, reductions=_ALL):
    """Poses Theorem 1 or 2 (or the minimum-gamma0 problem) on the whole
    box with multipliers (see the module docstring).

    ``factors`` are the model's :class:`ParameterFactor` (in the model's
    coordinates, as given). Returns an
    :class:`~drake_sparse.lmi_solve.LmiProblem` whose ``extra`` holds what
    the certificate needs (``"structure"``: the LMIs' rows and terms).
    """
    nx, nu, nz = model.nx, model.nu, model.nz
    red = reductions
    p = model.num_params
    lo, hi = model.rho_lower, model.rho_upper
    center, d = 0.5 * (lo + hi), 0.5 * (hi - lo)
    ranks = [f.rank for f in factors]
    Rx = [f.R[:nx] for f in factors]
    lay = _MultiplierLayout(
        nx=nx, nu=nu, nz=nz, selected=selected, ranks=ranks,
        scheduled=bool(scheduled and p), with_z=(norm == "h2"),
        with_g=minimise_gamma0 and norm == "hinf", center=center, Rx=Rx)
    m = model.evaluate(center) if p else model.evaluate(())
    varies_bw = bool(any(np.any(f.R[nx:]) for f in factors))
    eliminated = (red.eliminate_w and norm == "hinf" and not varies_bw
                  and not minimise_gamma0)
    gramian_implied = red.drop_implied and eliminated and gamma0 <= 1.0
    # The robust LMIs: (name, rows, actuator, nominal-matrix builder).
    specs = []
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
    structure = []
    for name, rows, a, kind in specs:
        terms = [_Terms(model, factors, lay, j, rows, actuator=a)
                 for j in range(p)]
        implied = kind == "gram" and gramian_implied
        keys = {t.j: lay.new_sym(f"{name}: S_{t.j}", t.width)
                for t in terms if t.width and not implied}
        structure.append(dict(name=name, rows=rows, actuator=a, kind=kind,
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
            Mc = _block([[HE + _Affine.constant(m.Bw @ m.Bw.T / g, n)],
                         [F + _Affine.constant(m.Dw @ m.Bw.T / g, n),
                          _Affine.constant(-g * np.eye(nz)
                                           + m.Dw @ m.Dw.T / g, n)]], n)
        elif kind == "brl":
            if minimise_gamma0:
                G_w = lay.scaled_identity(lay.ig, model.nw, -1.0)
                G_z = lay.scaled_identity(lay.ig, nz, -1.0)
            else:
                G_w = _Affine.constant(-gamma0 * np.eye(model.nw), n)
                G_z = _Affine.constant(-gamma0 * np.eye(nz), n)
            Mc = _block([[HE], [_Affine.constant(m.Bw.T, n), G_w],
                         [F, _Affine.constant(m.Dw, n), G_z]], n)
        elif kind == "h2":
            Mc = _block([[-lay.Z()], [F.T, -X]], n)
        elif kind == "gram":
            if varies_bw:
                Mc = _block([[HE], [_Affine.constant(m.Bw.T, n),
                                    _Affine.constant(-np.eye(model.nw), n)]],
                            n)
            else:
                Mc = HE + _Affine.constant(m.Bw @ m.Bw.T, n)
        else:
            s_ = kind
            gam = lay.scalar(lay.sgam.start + s_)
            row = _Affine(Wc.const[[st["actuator"]]],
                          Wc.coef[:, [st["actuator"]]])
            Mc = _block([[-gam], [row.T, -X]], n)
        if st["implied"]:
            # Implied by the bounded-real LMI on the box (its (1, 1)
            # block, gamma0 <= 1): only checked, at the centre.
            lmis.append(_Lmi(st["name"] + " at the centre", Mc, 0.0,
                             imposed=False))
            continue
        lmis.append(_robust_lmi(st["name"] + " on the box", Mc, st["terms"],
                                st["keys"], d, lay, X))
    if (not selected and norm == "hinf") or not red.drop_implied:
        # X > 0 is otherwise implied by the -X blocks.
        lmis.append(_Lmi("X > 0", -X, 0.0))
    cost, linear = lay.objective(norm=norm, gamma0=gamma0, alpha=alpha,
                                 selected=selected,
                                 minimise_gamma0=minimise_gamma0)
    linear = _set_margins(lmis, linear, eps)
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


def multiplier_data(problem, v, t, factors):
    """What the certificate needs, in the model's coordinates.

    ``v`` is the solution of ``problem``, built in the coordinates
    ``x = t x~``; every multiplier scales as ``t^2`` (the congruence
    ``diag(t I_x, I)`` of each LMI maps the factors as ``C -> t C``,
    ``Y -> Y``), ``V_j`` as ``t``.
    """
    lay = problem.layout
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
