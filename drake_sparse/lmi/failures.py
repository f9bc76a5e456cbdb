"""Fault-tolerant synthesis: Theorems 1 and 2 under actuator failures.

A failure of actuator ``i`` makes its force zero whatever the controller
commands (``u_i = 0``), so the closed loop of a scenario ``F`` (a sorted
tuple of failed actuators, :func:`~drake_sparse.common.spec.
failure_scenarios` of the selected ones) is the plant with the columns
``F`` of ``Bu`` and ``Du`` removed. Two kinds of tolerance (issue 19):

- **passive** (one controller): the theorem's LMIs of the healthy plant
  with ``gamma0`` and, for every scenario, the same LMIs of the plant with
  the failed columns of ``Bu`` and ``Du`` zeroed with ``gamma0_failed``,
  all in the one ``X`` and ``W(rho)``, so the problem stays convex. Each
  scenario keeps its Gramian bound ``He(A X + Bu_F W) + Bw Bw^T < 0``,
  so ``X`` is above every scenario's controllability Gramian and the
  shared per-actuator blocks ``[[-gamma_i, row_i W], [*, -X]] < 0`` bound
  ``||G_{w->u_i}||_H2^2 < gamma_i`` in every scenario (the proof of
  Theorems 1 and 2 applied to the scenario's closed loop). H2: each
  scenario has its own ``Z_F`` with ``tr(Z_F) < gamma0_failed^2``.
- **reconfigure** (a bank): one controller per scenario, each with its
  own ``X_F``, ``W_F(rho)`` whose rows of the failed actuators are not
  variables (so its gain uses only the healthy ones), the theorem's LMIs
  of the plant with ``gamma0_failed``, and its per-actuator blocks
  against the *shared* ``gamma_i``: the l1 objective on the healthy
  design's ``gamma_i`` still chooses the installed set, and each
  ``gamma_i <= gamma_UB`` bounds that actuator in every scenario.

Only the vertex formulation is supported (:data:`FAILURE_FORMULATIONS`);
the others are refused with one line. Scenarios are generated lazily and
only over the selected actuators (failing one that has no variables
changes nothing).

Minimum-gamma0 form (for the subset search and the polish): the healthy
bound is the variable ``g`` (as in :func:`~drake_sparse.lmi.gamma0.
minimum_gamma0`) while every scenario keeps ``gamma0_failed``; a set is
tolerant at ``(gamma0, gamma0_failed)`` exactly when the minimum ``g`` is
below ``gamma0`` (and it is infeasible for every ``gamma0`` when no
design meets the scenarios). A superset of a tolerant set is tolerant
(the added actuator's rows of ``W`` zero; its failure is then the healthy
case, which meets ``gamma0 <= gamma0_failed``), so ``g`` is monotone and
the subset search's pruning holds unchanged.
"""

from collections.abc import Sequence
from typing import Any

import numpy as np

from drake_sparse.common.errors import InvalidArgumentError
from drake_sparse.common.spec import FailureSpec, failure_scenarios
from drake_sparse.lmi.algebra import Affine, Layout, LayoutOps
from drake_sparse.lmi.solve import (
    Lmi,
    LmiProblem,
    Reductions,
    in_coordinates,
    set_margins,
)
from drake_sparse.lmi.vertex import build_vertex_problem, vertex_program_size
from drake_sparse.model.lpv import AffineLpvModel

__all__ = [
    "FAILURE_FORMULATIONS",
    "FailureLayout",
    "ScenarioLayout",
    "build_failure_problem",
    "build_scenario_problem",
    "check_failure_formulation",
    "failure_program_size",
    "scenario_model",
]

_ALL = Reductions()

#: The formulations the failure scenarios are posed in.
FAILURE_FORMULATIONS: tuple[str, ...] = ("vertices",)

# The scenario LMIs of a passive design (the per-actuator blocks are the
# healthy problem's, shared).
_SCENARIO_LMIS = ("bounded-real LMI", "H2 output LMI", "Gramian bound")


def check_failure_formulation(formulation: str) -> None:
    """Refuses a formulation the failure scenarios are not posed in.

    Raises
    ------
    InvalidArgumentError
        One line naming the formulation and the supported ones.
    """
    if formulation not in FAILURE_FORMULATIONS:
        raise InvalidArgumentError(
            f"formulation={formulation!r} is not supported with failures "
            f"(failure tolerance is posed in {FAILURE_FORMULATIONS}); use "
            "formulation='vertices' (--formulation vertices)"
        )


def scenario_model(model: AffineLpvModel,
                   failed: Sequence[int]) -> AffineLpvModel:
    """The plant with the failed actuators' columns of ``Bu``, ``Du`` zero.

    Parameters
    ----------
    model : AffineLpvModel
    failed : sequence of int
        The failed actuators.

    Returns
    -------
    AffineLpvModel
        Same sizes and box: a failed actuator's force is zero whatever is
        commanded (the performance output sees the force applied).

    Examples
    --------
    >>> import numpy as np
    >>> m = AffineLpvModel(A=-np.eye(2), Bu=np.eye(2), Bw=np.ones((2, 1)),
    ...     Cz=np.eye(2), Du=np.zeros((2, 2)), Dw=np.zeros((2, 1)))
    >>> scenario_model(m, [1]).Bu[0]
    array([[1., 0.],
           [0., 0.]])
    """
    f = list(failed)
    Bu, Du = model.Bu.copy(), model.Du.copy()
    Bu[:, :, f] = 0.0
    Du[:, :, f] = 0.0
    return AffineLpvModel(A=list(model.A), Bu=list(Bu), Bw=list(model.Bw),
                          Cz=list(model.Cz), Du=list(Du), Dw=list(model.Dw),
                          rho_lower=model.rho_lower, rho_upper=model.rho_upper)


class FailureLayout(LayoutOps):
    """The decision vector of a fault-tolerant problem.

    The healthy problem's :class:`~drake_sparse.lmi.algebra.Layout` first
    (so ``sgam``, ``sz``, ``ig`` and :meth:`unpack` are the healthy
    design's), then each scenario's own variables: ``Z_F`` (passive, H2),
    or ``X_F``, ``W_F``, the Gram bounds and ``Z_F`` (reconfigure).
    """

    def __init__(self, nominal: Layout, n: int, mode: str) -> None:
        self.nominal = nominal
        self.n = n
        self.ns = nominal.ns
        self.sz = nominal.sz
        self.iuz = nominal.iuz
        self.sgam = nominal.sgam
        self.ig = nominal.ig
        self.mode = mode
        # Per scenario: (failed, its layout, the global index of each of
        # its local variables).
        self.scenarios: list[tuple[tuple[int, ...], Layout, np.ndarray]] = []

    def unpack(
        self, v: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """The healthy design's ``(X, W, gammas, Z)``."""
        return self.nominal.unpack(v[: self.nominal.n])

    def unpack_scenarios(self, v: np.ndarray,
                         t: float = 1.0) -> list[dict[str, Any]]:
        """Per scenario ``failed`` and ``Z`` (and for reconfigure ``X``,
        ``W`` with ``nu`` rows), in the coordinates ``x = t x~`` undone."""
        out = []
        for failed, lay, imap in self.scenarios:
            X, W, _, Z = lay.unpack(v[imap])
            d: dict[str, Any] = {"failed": list(failed), "Z": Z}
            if self.mode == "reconfigure":
                d.update(X=t * t * X, W=t * W)
            out.append(d)
        return out


class _Embedded(Affine):
    """A sub-problem's Affine as an Affine of the global vector, its
    coefficient stack built only when read (one LMI at a time: the global
    stacks of all scenarios together would take gigabytes on the wing)."""

    __slots__ = ("_local", "_imap", "_n")

    def __init__(self, M: Affine, imap: np.ndarray, n: int) -> None:
        self.const = M.const
        self._local = M.coef
        self._imap = imap
        self._n = n

    @property
    def coef(self) -> np.ndarray:  # type: ignore[override]
        out = np.zeros((self._n,) + self.const.shape)
        out[self._imap] = self._local
        return out


def _embed(M: Affine, imap: np.ndarray, n: int) -> Affine:
    """``M`` of a sub-problem's vector as an Affine of the global one."""
    return _Embedded(M, imap, n)


def _local_map(sub: Layout, nominal: Layout, *, shared: bool,
               start: int) -> tuple[np.ndarray, int]:
    """The global index of each of ``sub``'s variables: the shared ones
    (``X``, ``W``, Gram bounds for passive; always ``gamma_i``) onto the
    healthy problem's, the others from ``start``."""
    imap = np.full(sub.n, -1)
    nxt = start

    def own(sl: slice) -> None:
        nonlocal nxt
        k = sl.stop - sl.start
        imap[sl] = np.arange(nxt, nxt + k)
        nxt += k

    if shared:
        # Same selected set, same layout: X, W and the Gram bounds are the
        # healthy ones.
        imap[sub.sx] = np.arange(nominal.sx.start, nominal.sx.stop)
        imap[sub.sw] = np.arange(nominal.sw.start, nominal.sw.stop)
        imap[sub.sh] = np.arange(nominal.sh.start, nominal.sh.stop)
    else:
        own(sub.sx)
        own(sub.sw)
        own(sub.sh)
    # gamma_i of each selected actuator of the scenario: the healthy one.
    pos = {a: t for t, a in enumerate(nominal.selected)}
    imap[sub.sgam] = [nominal.sgam.start + pos[a] for a in sub.selected]
    own(sub.sz)
    assert np.all(imap >= 0)
    return imap, nxt


def _scenario_list(selected: Sequence[int], k: int) -> list[tuple[int, ...]]:
    """The scenarios of up to ``k`` failures of ``selected`` (all of them
    failed at most; lazily generated, listed once per build)."""
    return list(failure_scenarios(selected, min(int(k), len(selected))))


def failure_program_size(
    model: AffineLpvModel, *, failures: FailureSpec, norm: str,
    gamma0: float, selected: Sequence[int], pw: int,
    minimise_gamma0: bool = False, reductions: Reductions = _ALL,
) -> tuple[int, list[tuple[int, int]]]:
    """The size of :func:`build_failure_problem`'s program (an upper
    estimate: each scenario counted as a whole healthy problem).

    Returns
    -------
    tuple
        ``(n, blocks)`` as :func:`~drake_sparse.lmi.vertex.
        vertex_program_size`.
    """
    n0, blocks = vertex_program_size(
        model, norm=norm, gamma0=gamma0, selected=selected, pw=pw,
        minimise_gamma0=minimise_gamma0, reductions=reductions)
    count = 1 + len(_scenario_list(selected, failures.k))
    n = n0 * (count if failures.mode == "reconfigure" else 1)
    if failures.mode != "reconfigure" and norm == "h2":
        n += (count - 1) * model.nz * (model.nz + 1) // 2
    return n, [(size, c * count) for size, c in blocks]


def build_failure_problem(
    model: AffineLpvModel, *, failures: FailureSpec, norm: str,
    gamma0: float, gamma_ub: float, alpha: np.ndarray,
    selected: Sequence[int], pw: int, eps: float,
    minimise_gamma0: bool = False, reductions: Reductions = _ALL,
) -> LmiProblem:
    """The fault-tolerant program (module docstring), vertex form.

    Parameters
    ----------
    model : AffineLpvModel
        The plant (in the coordinates the caller chose).
    failures : FailureSpec
        ``k``, ``gamma0_failed`` and the mode.
    norm, gamma0, gamma_ub, alpha, selected, pw, eps, minimise_gamma0, \
reductions
        As :func:`~drake_sparse.lmi.vertex.build_vertex_problem` (the
        healthy problem).

    Returns
    -------
    LmiProblem
        Its layout a :class:`FailureLayout`; the LMIs of scenario ``F``
        named ``"failed [F]: ..."``; the cost the healthy problem's.
    """
    nominal = build_vertex_problem(
        model, norm=norm, gamma0=gamma0, gamma_ub=gamma_ub, alpha=alpha,
        selected=selected, pw=pw, eps=eps, minimise_gamma0=minimise_gamma0,
        reductions=reductions)
    nlay = nominal.layout
    assert isinstance(nlay, Layout)
    passive = failures.mode == "passive"
    subs = []
    nxt = nlay.n
    for failed in _scenario_list(selected, failures.k):
        if passive:
            sub_sel = list(selected)
            sub_model = scenario_model(model, failed)
        else:
            sub_sel = [a for a in selected if a not in failed]
            sub_model = model
        sub = build_vertex_problem(
            sub_model, norm=norm,
            gamma0=failures.gamma0_failed,
            gamma_ub=gamma_ub, alpha=alpha[[list(selected).index(a)
                                            for a in sub_sel]],
            selected=sub_sel, pw=pw, eps=eps,
            minimise_gamma0=False, reductions=reductions)
        slay = sub.layout
        assert isinstance(slay, Layout)
        imap, nxt = _local_map(slay, nlay, shared=passive, start=nxt)
        subs.append((failed, sub, slay, imap))
    n = nxt
    lay = FailureLayout(nlay, n, failures.mode)
    ident = np.arange(nlay.n)
    lmis = [Lmi(x.name, _embed(x.M, ident, n), 0.0, x.imposed)
            for x in nominal.lmis]
    linear: list[tuple[str, np.ndarray, float]] = []
    for name, a, b, _ in nominal.linear:
        row = np.zeros(n)
        row[ident] = a
        linear.append((name, row, b))
    cost = np.zeros(n)
    cost[ident] = nominal.cost
    for failed, sub, slay, imap in subs:
        tag = f"failed {list(failed)}: "
        for x in sub.lmis:
            if passive and not x.name.startswith(_SCENARIO_LMIS):
                continue  # the shared per-actuator blocks: once
            lmis.append(Lmi(tag + x.name, _embed(x.M, imap, n), 0.0,
                            x.imposed))
        for name, a, b, _ in sub.linear:
            if passive and not name.startswith("tr(Z)"):
                continue
            row = np.zeros(n)
            row[imap] = a
            linear.append((tag + name, row, b))
        lay.scenarios.append((tuple(failed), slay, imap))
    margins = set_margins(lmis, linear, eps)
    return LmiProblem(layout=lay, lmis=lmis, linear=margins, cost=cost,
                      gamma_ub=gamma_ub, formulation="vertices",
                      extra={"failures": failures})


def make_failure_builder(
    model: AffineLpvModel, *, failures: FailureSpec, formulation: str,
    **kw: Any,
) -> Any:
    """``build(t, eps)`` of the fault-tolerant problem (see
    :func:`~drake_sparse.lmi.formulations.make_builder`)."""
    check_failure_formulation(formulation)
    if failures.mode == "passive" and failures.lyapunov is not None:
        # The scenario-dependent Lyapunov matrices held fixed (the passive
        # descent's, drake_sparse.lmi.passive): an LMI in W and gamma_i.
        lyap = dict(failures.lyapunov)
        minimise = bool(kw.pop("minimise_gamma0", False))

        def build_fixed(t: float, eps: float) -> LmiProblem:
            return build_scenario_problem(
                in_coordinates(model, t), failures=failures, eps=eps,
                fixed="lyapunov", lyapunov=lyap,
                objective="minimum" if minimise else "l1", t=t, **kw)
        return build_fixed

    def build(t: float, eps: float) -> LmiProblem:
        return build_failure_problem(in_coordinates(model, t),
                                     failures=failures, eps=eps, **kw)
    return build


# ----------------------------------------- scenario-dependent Lyapunov --
#
# The passive problem with one X for every plant (above) is a sufficient
# condition that is far too conservative on the wing (docs/failures.md).
# Its less conservative form keeps ONE controller K(rho) and gives every
# scenario F its own Lyapunov matrix X_F (the healthy loop X_0): the
# scenario's LMIs are Theorem 1 or 2 at (X_F, W_F = K X_F). That is
# bilinear in (K, X_F); it is solved by the alternating scheme of the
# "iterative LMI" literature (e.g. the analysis/synthesis alternation of
# El Ghaoui & Balakrishnan, "Synthesis of fixed-structure controllers via
# numerical optimization", CDC 1994; the multiobjective motivation for
# X_F per objective as in Scherer, Gahinet & Chilali, IEEE TAC 1997):
#
# - gain fixed ("gain" step): W_F = K X_F is linear in X_F, so every
#   scenario's LMIs are LMIs in its own X_F (an analysis of K);
# - Lyapunov matrices fixed ("lyapunov" step): with W the healthy
#   variable and K = W X_0^-1, W_F = W X_0^-1 X_F is linear in W, so the
#   LMIs are LMIs in W (a synthesis at fixed X_F).
#
# Both are substitutions v = S u + c of the variables of the vertex-form
# problems of each plant, so the theorem's LMIs (and their exact
# reductions) are reused unchanged. Each scenario keeps its own Gramian
# bound and per-actuator blocks [[-gamma_i, row_i W_F], [*, -X_F]] < 0
# against the shared gamma_i (for its surviving actuators): X_F is above
# the scenario's controllability Gramian, so gamma_i bounds
# ||G_{w->u_i}||_H2^2 in every scenario, as for the common X. Every
# iterate is a design certified by its own (X_F, W_F).


class ScenarioLayout(FailureLayout):
    """The decision vector ``u`` of a scenario-Lyapunov passive problem.

    Each plant's (healthy, then every scenario's) vertex-form vector is
    ``v_P = S_P u + c_P``; :meth:`unpack` is the healthy design's
    ``(X_0, W, gammas, Z_0)``, :meth:`unpack_scenarios` each scenario's
    ``X_F``, ``W_F = K X_F`` and ``Z_F``. ``i_scale`` is the index of the
    descent's scale ``s`` (None outside the descent).
    """

    def __init__(self, nominal: Layout, n: int, *, sgam: slice, sz: slice,
                 ig: int | None, i_scale: int | None,
                 maps: list[tuple[tuple[int, ...], Layout, np.ndarray,
                                  np.ndarray]]) -> None:
        super().__init__(nominal, n, "passive")
        self.sgam = sgam
        self.sz = sz
        self.ig = ig
        self.i_scale = i_scale
        self.maps = maps
        self.scenarios = [(f, lay, np.arange(0)) for f, lay, _, _ in maps[1:]]

    def _local(self, j: int, u: np.ndarray) -> np.ndarray:
        _, _, S, c = self.maps[j]
        return np.asarray(S @ u + c)

    def unpack(
        self, v: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """The healthy design's ``(X_0, W, gammas, Z_0)``."""
        return self.nominal.unpack(self._local(0, v))

    def unpack_scenarios(self, v: np.ndarray,
                         t: float = 1.0) -> list[dict[str, Any]]:
        """Per scenario ``failed``, ``X``, ``W`` (``K X_F``, the failed
        rows zero) and ``Z``, in the model's coordinates."""
        out = []
        for j, (failed, lay, _, _) in enumerate(self.maps[1:], start=1):
            X, W, _, Z = lay.unpack(self._local(j, v))
            out.append({"failed": list(failed), "X": t * t * X,
                        "W": t * W, "Z": Z})
        return out


class _Substituted(Affine):
    """``M(S u + c)`` as an Affine of ``u``, its coefficient stack built
    only when read (as :class:`_Embedded`)."""

    __slots__ = ("_local", "_S")

    def __init__(self, M: Affine, S: np.ndarray, c: np.ndarray) -> None:
        coef = M.coef
        self.const = M.const + np.tensordot(c, coef, axes=1)
        self._local = coef
        self._S = S

    @property
    def coef(self) -> np.ndarray:  # type: ignore[override]
        used = np.flatnonzero(np.any(self._local != 0, axis=(1, 2)))
        return np.tensordot(self._S[used].T, self._local[used], axes=1)


def _tri_index(n: int) -> np.ndarray:
    """``idx[a, b]``: the position of ``X[a, b]`` in the packed upper
    triangle (the vertex layout's ``x``)."""
    iu = np.triu_indices(n)
    idx = np.zeros((n, n), dtype=int)
    idx[iu] = np.arange(len(iu[0]))
    idx[iu[1], iu[0]] = np.arange(len(iu[0]))
    return idx


def build_scenario_problem(
    model: AffineLpvModel, *, failures: FailureSpec, norm: str,
    gamma0: float, gamma_ub: float, alpha: np.ndarray,
    selected: Sequence[int], pw: int, eps: float,
    fixed: str, lyapunov: dict[tuple[int, ...], np.ndarray] | None = None,
    gain: np.ndarray | None = None, objective: str = "l1",
    t: float = 1.0, reductions: Reductions = _ALL,
) -> LmiProblem:
    """The passive problem with a Lyapunov matrix per scenario, one step.

    Parameters
    ----------
    model : AffineLpvModel
        The plant in the coordinates ``x = t x~`` (``t`` below).
    failures : FailureSpec
        ``mode`` must be ``"passive"``.
    norm, gamma0, gamma_ub, alpha, selected, pw, eps, reductions
        As :func:`build_failure_problem`.
    fixed : {"lyapunov", "gain"}
        What is held: the Lyapunov matrices ``lyapunov`` (a variable
        ``W``, ``K = W X_0^-1``) or the gain ``gain`` (variable ``X_F``).
    lyapunov : dict, optional
        ``{(): X_0, F: X_F, ...}`` in the model's own coordinates (every
        scenario of ``selected`` needed).
    gain : numpy.ndarray, optional
        ``K`` coefficients ``(1 + pw, nu, nx)`` in the model's coordinates.
    objective : {"l1", "minimum", "descent"}
        The weighted l1 of the ``gamma_i`` (healthy ``gamma0``, scenarios
        ``gamma0_failed``); the smallest healthy ``gamma0`` (scenarios
        ``gamma0_failed``); or the smallest scale ``s`` with the healthy
        bound ``s gamma0`` and every scenario's ``s gamma0_failed`` (H2:
        ``s`` scales the squared bounds).
    t : float, optional
        The state scaling of ``model``.

    Returns
    -------
    LmiProblem
        Its layout a :class:`ScenarioLayout`.
    """
    if failures.mode != "passive" or fixed not in (
            "lyapunov", "gain", "common"):
        raise InvalidArgumentError(
            f"build_scenario_problem: fixed={fixed!r} with mode "
            f"{failures.mode!r} (needs 'lyapunov', 'gain' or 'common', "
            "passive)")
    sel = list(selected)
    nx = model.nx
    plants: list[tuple[tuple[int, ...], AffineLpvModel, float]] = [
        ((), model, gamma0)]
    plants += [(f, scenario_model(model, f), failures.gamma0_failed)
               for f in _scenario_list(sel, failures.k)]
    if fixed == "lyapunov":
        missing = [list(f) for f, _, _ in plants if lyapunov is None
                   or np.shape(lyapunov.get(f, ())) != (nx, nx)]
        if missing:
            raise InvalidArgumentError(
                f"lyapunov must hold an {nx} x {nx} matrix for the healthy "
                f"loop () and every scenario; missing or misshapen for "
                f"{missing}")
    elif fixed == "gain" and (gain is None or np.ndim(gain) != 3 or np.shape(
            gain)[1:] != (model.nu, nx) or np.shape(gain)[0] < 1 + pw):
        raise InvalidArgumentError(
            f"gain must be K coefficients of shape ({1 + pw}, {model.nu}, "
            f"{nx}), got {np.shape(gain) if gain is not None else None}")
    tri = _tri_index(nx)
    nsym = nx * (nx + 1) // 2
    # Reduced variables, allocated in order.
    count = 0

    def new(k: int) -> np.ndarray:
        nonlocal count
        out = np.arange(count, count + k)
        count += k
        return out

    i_gam = new(len(sel))
    i_scale = int(new(1)[0]) if objective == "descent" else None
    i_w: np.ndarray | None = None
    i_x: np.ndarray | None = None
    lyap: dict[tuple[int, ...], np.ndarray] = dict(lyapunov or {})
    if fixed == "common":
        # The common-X form (every plant in the one X and W, as
        # build_failure_problem), posed here for the descent's start.
        i_x = new(nsym)
        i_w = new((1 + pw) * len(sel) * nx)
    elif fixed == "lyapunov":
        X0 = np.asarray(lyap[()], dtype=float)
        i_w = new((1 + pw) * len(sel) * nx)
    else:
        assert gain is not None
        Kt = t * np.asarray(gain, dtype=float)[: 1 + pw]  # K~ = t K
    built = []
    for failed, pm, bound in plants:
        healthy = not failed
        mg = objective == "descent" or (objective == "minimum" and healthy)
        prob = build_vertex_problem(
            pm, norm=norm, gamma0=bound, gamma_ub=gamma_ub, alpha=alpha,
            selected=sel, pw=pw, eps=eps, minimise_gamma0=mg,
            reductions=reductions)
        built.append((failed, prob, bound, mg))
    # The maps, per plant: sparse pieces assembled into dense S, c.
    entries: list[tuple[list[tuple[int, int, float]], dict[int, float]]] = []
    extra_linear: list[tuple[int, float]] = []  # (plant, bound^2)
    healthy_z = healthy_ig = None
    for j, (failed, prob, bound, _) in enumerate(built):
        lay = prob.layout
        assert isinstance(lay, Layout)
        trip: list[tuple[int, int, float]] = []  # (local, u index, coef)
        const: dict[int, float] = {}
        # gamma_i: the shared ones.
        for s_ in range(len(sel)):
            trip.append((lay.sgam.start + s_, int(i_gam[s_]), 1.0))
        # X_P.
        if fixed == "lyapunov":
            XP = np.asarray(lyap[failed], dtype=float) / (t * t)
            for k, v in enumerate(XP[np.triu_indices(nx)]):
                const[lay.sx.start + k] = float(v)
            T = np.linalg.solve(X0, np.asarray(lyap[failed], float))
        else:
            if fixed == "gain":
                i_x = new(nsym)
            assert i_x is not None
            for k in range(nsym):
                trip.append((lay.sx.start + k, int(i_x[k]), 1.0))
        # W_P = K X_P; the failed actuators' rows zero (their force is).
        for jj in range(1 + pw):
            for s_, a in enumerate(sel):
                if a in failed:
                    continue
                base = lay.sw.start + (jj * len(sel) + s_) * nx
                for c in range(nx):
                    wb = (jj * len(sel) + s_) * nx
                    if fixed == "common":
                        assert i_w is not None
                        trip.append((base + c, int(i_w[wb + c]), 1.0))
                    elif fixed == "lyapunov":
                        assert i_w is not None
                        for d in range(nx):
                            if T[d, c] != 0.0:
                                trip.append((base + c, int(i_w[wb + d]),
                                             float(T[d, c])))
                    else:
                        assert i_x is not None
                        for d in range(nx):
                            if Kt[jj, a, d] != 0.0:
                                trip.append((base + c, int(i_x[tri[d, c]]),
                                             float(Kt[jj, a, d])))
        # Z_P, the Gram bounds: own (the failed actuators' Gram bounds are
        # not in any kept LMI: zero).
        if lay.sz.stop > lay.sz.start:
            iz = new(lay.sz.stop - lay.sz.start)
            if not failed:
                healthy_z = iz
            for k in range(len(iz)):
                trip.append((lay.sz.start + k, int(iz[k]), 1.0))
        for s_, a in enumerate(sel):
            st = lay.sh.start + s_ * lay.ng
            if a in failed or (failed and fixed == "common"):
                continue
            ih = new(lay.ng)
            for k in range(lay.ng):
                trip.append((st + k, int(ih[k]), 1.0))
        if lay.ig is not None:
            if objective == "descent":
                assert i_scale is not None
                trip.append((lay.ig, i_scale, float(bound)))
            else:
                healthy_ig = int(new(1)[0])
                trip.append((lay.ig, healthy_ig, 1.0))
        if objective == "descent" and norm == "h2":
            extra_linear.append((j, float(bound) ** 2))
        entries.append((trip, const))
    n = count
    lmis: list[Lmi] = []
    linear: list[tuple[str, np.ndarray, float]] = []
    cost = np.zeros(n)
    maps = []
    for j, ((failed, prob, _, _), (trip, const)) in enumerate(
            zip(built, entries, strict=True)):
        lay = prob.layout
        assert isinstance(lay, Layout)
        S = np.zeros((lay.n, n))
        c0 = np.zeros(lay.n)
        for loc, iu_, co in trip:
            S[loc, iu_] += co
        for loc, val in const.items():
            c0[loc] = val
        maps.append((failed, lay, S, c0))
        tag = f"failed {list(failed)}: " if failed else ""
        # The failed actuators' blocks (their force is zero); with the
        # common X every scenario's blocks are the healthy ones: once.
        drop = tuple(f"actuator {a} " for a in (
            sel if fixed == "common" else failed)) if failed else ()
        for x in prob.lmis:
            if drop and x.name.startswith(drop):
                continue
            M = _Substituted(x.M, S, c0)
            if not np.any(x.M.coef[np.any(S != 0, axis=1)] != 0):
                continue  # constant here (an X held fixed, X > 0)
            lmis.append(Lmi(tag + x.name, M, 0.0, x.imposed))
        for name, arow, b, _ in prob.linear:
            if drop and name.startswith(drop):
                continue
            linear.append((tag + name, arow @ S, float(b - arow @ c0)))
        if j == 0 and objective != "descent":
            cost = prob.cost @ S
    for j, b2 in extra_linear:
        # H2 descent: tr(Z_P) <= s bound_P^2.
        assert i_scale is not None
        lay = maps[j][1]
        row = np.zeros(lay.n)
        row[lay.z_diagonal()] = 1.0
        r = row @ maps[j][2]
        r[i_scale] -= b2
        tag = f"failed {list(maps[j][0])}: " if maps[j][0] else ""
        linear.append((tag + "tr(Z) < s gamma0^2", r, 0.0))
    if objective == "descent":
        assert i_scale is not None
        cost[i_scale] = 1.0
    nlay = built[0][1].layout
    assert isinstance(nlay, Layout)
    sz = (slice(int(healthy_z[0]), int(healthy_z[-1]) + 1)
          if healthy_z is not None else slice(n, n))
    lay_out = ScenarioLayout(
        nlay, n, sgam=slice(int(i_gam[0]), int(i_gam[-1]) + 1) if len(sel)
        else slice(0, 0), sz=sz, ig=healthy_ig, i_scale=i_scale, maps=maps)
    margins = set_margins(lmis, linear, eps)
    return LmiProblem(layout=lay_out, lmis=lmis, linear=margins, cost=cost,
                      gamma_ub=gamma_ub, formulation="vertices",
                      extra={"failures": failures, "scenario_form": fixed})
