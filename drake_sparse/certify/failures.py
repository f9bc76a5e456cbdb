"""Actuator failures: the scenarios, and the closed loop under each.

A failure of actuator ``i`` means its force is zero whatever the controller
commands (issue 19): the plant and the performance output see the force
actually applied, so the closed loop under the failure of the set ``F`` is
the nominal one with the columns ``F`` of ``Bu`` and ``Du`` removed,

``A_F(rho) = A(rho) + Bu_F(rho) K_F(rho)``,
``C_F(rho) = Cz(rho) + Du_F(rho) K_F(rho)``,

where ``K_F`` is the gain acting under that failure: the nominal
``K(rho) = W(rho) X^-1`` for a design with no failure specification (and
for a passive tolerant one), the bank's gain ``scenario_gain(F, rho)``
for a reconfiguring one. A scenario is a sorted tuple of failed actuator
indices (0-based model columns);
:func:`~drake_sparse.common.spec.failure_scenarios` enumerates those of up
to ``k`` of a design's active actuators lazily (their number grows as the
number of subsets, :func:`count_failure_scenarios`).

:func:`analyze_failures` evaluates, for any design, every scenario at the
frozen points the certificate uses (the box's vertices, or its adversarial
vertices beyond ``MAX_VERTEX_PARAMS`` parameters, and the certificate's
interior samples), with the certificate's norm code
(:mod:`drake_sparse.certify.norms`) and its stability test; unstable
scenarios are reported as such (norm ``inf``). The result is data
(:class:`FailureAnalysis`, one :class:`ScenarioResult` per scenario) with a
text table (:meth:`FailureAnalysis.table`).

:func:`certify_failure_scenarios` is the per-scenario part of the
independent certificate of a tolerant design: the closed-loop checks of
:func:`~drake_sparse.certify.certify.certify_design` (Hurwitz, the
performance norm against ``gamma0_failed``, ``||w -> u_j||_H2 <
sqrt(gamma_j)`` for the surviving actuators) at the same points, recorded
with :func:`~drake_sparse.certify.certificate.check_record` and the
certificate's tolerances. Nothing here uses the LMI solve.

Examples
--------
>>> count_failure_scenarios(3, 2)
6
"""

import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from drake_sparse.certify.box import MAX_VERTEX_PARAMS, adversarial_vertices
from drake_sparse.certify.certificate import check_record
from drake_sparse.certify.certify import DEFAULT_TOLERANCES, certify_design
from drake_sparse.certify.norms import h2_norm, hinf_norm
from drake_sparse.common.errors import InvalidArgumentError
from drake_sparse.common.spec import (
    failure_scenarios,
    validate_actuators,
    validate_norm,
)
from drake_sparse.model.lpv import AffineLpvModel, LtiMatrices

__all__ = [
    "FailureAnalysis",
    "FailureCertificate",
    "FailureDesign",
    "ScenarioResult",
    "analyze_failures",
    "certify_failure_scenarios",
    "count_failure_scenarios",
    "failed_closed_loop",
    "failed_model",
    "validate_failure_count",
    "validate_gamma0_failed",
]

_LABEL = {"hinf": "H-infinity", "h2": "H2"}


class FailureDesign(Protocol):
    """What the failure analysis reads of a design (a
    :class:`~drake_sparse.design.sparse_design.SparseDesign` is one; a
    protocol, as the design layer sits above this one). A design may also
    have ``scenario_gain(failed, rho) -> (nu, nx)`` (the gain acting under
    a failure; a tolerant design's), ``certificate`` (its points' count
    and seed are reused), ``X`` and ``W`` (for the adversarial vertices
    of a model with many parameters)."""

    norm: str
    gamma0: float
    actuators: list[int]
    model: AffineLpvModel

    def gain(self, rho: Any = ()) -> np.ndarray:
        """``K(rho)``, shape ``(nu, nx)``."""
        ...


# ----------------------------------------------------------- scenarios --


def validate_failure_count(k: Any, num_active: int, *,
                           name: str = "k") -> int:
    """``k`` as an int in ``[1, num_active]``, or a one-line error.

    Raises
    ------
    InvalidArgumentError
        Naming ``name``: not an integer, below 1, or larger than the
        number of active actuators.

    Examples
    --------
    >>> validate_failure_count(1, 3)
    1
    """
    integral = isinstance(k, numbers.Integral) or (
        isinstance(k, numbers.Real) and math.isfinite(float(k))
        and float(k).is_integer()
    )
    if isinstance(k, bool) or not integral:
        raise InvalidArgumentError(
            f"{name} must be an integer number of failed actuators, got {k!r}"
        )
    k = int(k)
    if k < 1:
        raise InvalidArgumentError(
            f"{name} must be at least 1 (failures of up to {name} actuators "
            f"at once), got {k}"
        )
    if k > num_active:
        raise InvalidArgumentError(
            f"{name} = {k} is larger than the design's {num_active} active "
            "actuators"
        )
    return k


def validate_gamma0_failed(gamma0_failed: Any, gamma0: float, *,
                           name: str = "gamma0_failed") -> float:
    """``gamma0_failed`` as a float ``>= gamma0``, or a one-line error.

    A failure cannot improve on the healthy loop's bound, so a
    ``gamma0_failed`` below ``gamma0`` is refused.

    Raises
    ------
    InvalidArgumentError
        Naming ``name``: not a finite positive number, or below
        ``gamma0``.

    Examples
    --------
    >>> validate_gamma0_failed(0.3, 0.15)
    0.3
    """
    ok = isinstance(gamma0_failed, numbers.Real) and not isinstance(
        gamma0_failed, bool)
    v = float(gamma0_failed) if ok else math.nan
    if not (math.isfinite(v) and v > 0):
        raise InvalidArgumentError(
            f"{name} must be a positive finite number, got {gamma0_failed!r}"
        )
    if v < gamma0:
        raise InvalidArgumentError(
            f"{name} = {v:g} is below gamma0 = {gamma0:g} (the bound under "
            "a failure cannot be tighter than the healthy one)"
        )
    return v


def count_failure_scenarios(num_active: int, k: int) -> int:
    """How many scenarios of up to ``k`` failures ``num_active`` actuators
    have: ``sum_{j=1..k} C(num_active, j)``."""
    return sum(math.comb(int(num_active), j) for j in range(1, int(k) + 1))


def failed_closed_loop(
    m: LtiMatrices, K: np.ndarray, failed: Sequence[int],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The frozen closed loop with the columns ``failed`` of ``Bu`` and
    ``Du`` removed: ``(A + Bu_F K, Bw, Cz + Du_F K, Dw)``.

    The failed actuators' commands (rows of ``K``) reach nothing, so the
    result does not depend on them.
    """
    Bu, Du = m.Bu.copy(), m.Du.copy()
    cols = list(failed)
    Bu[:, cols] = 0.0
    Du[:, cols] = 0.0
    return m.A + Bu @ K, m.Bw, m.Cz + Du @ K, m.Dw


# ------------------------------------------------------------- results --


@dataclass(frozen=True)
class ScenarioResult:
    """The closed loop under one failure scenario, worst over the points.

    Attributes
    ----------
    failed : tuple of int
        The failed actuators (0-based; empty: the healthy loop).
    worst_norm : float
        The largest closed-loop norm of ``w -> z`` over the points (the
        design's norm); ``inf`` when the loop is unstable at some point.
    worst_rho : tuple of float or None
        Where that was found.
    worst_where : str or None
        The same in words (``"vertex rho = [...]"`` or ``"sample ..."``).
    stable : bool
        Hurwitz at every point (``max Re eig < -stability_rtol
        ||A_F||``).
    max_real_part : float
        The largest real part of a closed-loop eigenvalue over the points.
    max_relative_real_part : float
        The largest ``max Re eig(A_F) / ||A_F||_2`` over the points (what
        ``stability_rtol`` is compared with).
    num_unstable : int
        At how many points the loop was not stable.
    actuator_h2 : dict of int to float
        Per surviving active actuator ``j``, the worst
        ``||w -> u_j||_H2`` (``inf`` where unstable).
    meets : bool or None
        ``worst_norm <= gamma0_failed`` (within the certificate's
        ``norm_rtol``); None when no ``gamma0_failed`` was given. For the
        healthy row it is measured against ``gamma0``.
    """

    failed: tuple[int, ...]
    worst_norm: float
    worst_rho: tuple[float, ...] | None
    worst_where: str | None
    stable: bool
    max_real_part: float
    max_relative_real_part: float
    num_unstable: int
    actuator_h2: dict[int, float] = field(default_factory=dict)
    meets: bool | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (non-finite floats as the strings ``"inf"``...)."""
        return {
            "failed": list(self.failed),
            "worst_norm": _enc(self.worst_norm),
            "worst_rho": None if self.worst_rho is None else list(
                self.worst_rho),
            "worst_where": self.worst_where,
            "stable": self.stable,
            "max_real_part": _enc(self.max_real_part),
            "max_relative_real_part": _enc(self.max_relative_real_part),
            "num_unstable": self.num_unstable,
            "actuator_h2": {str(j): _enc(v)
                            for j, v in self.actuator_h2.items()},
            "meets": self.meets,
        }


def _enc(v: float) -> float | str:
    return v if math.isfinite(v) else str(v)


@dataclass
class FailureAnalysis:
    """Every failure scenario of up to ``k`` actuators of a design.

    Attributes
    ----------
    norm : str
        ``"hinf"`` or ``"h2"`` (the design's).
    gamma0 : float
        The design's healthy bound.
    gamma0_failed : float or None
        The bound each failure scenario is compared with (None: none).
    k : int
        Failures of up to ``k`` actuators at once.
    actuators : list of int
        The design's active actuators.
    gain_source : str
        ``"nominal"`` (the design's gain, the failed rows reaching
        nothing) or ``"scenario_gain"`` (the design's own gain per
        scenario, e.g. a reconfiguring bank).
    nominal : ScenarioResult
        The healthy loop, at the same points.
    scenarios : list of ScenarioResult
        One per scenario, by size then lexicographically.
    num_vertices, num_samples : int
        The points: vertices (or adversarial vertices) and samples.
    seed : int
        Seed of the samples.
    tolerances : dict
        ``stability_rtol``, ``hinf_rtol``, ``norm_rtol`` used.
    """

    norm: str
    gamma0: float
    gamma0_failed: float | None
    k: int
    actuators: list[int]
    gain_source: str
    nominal: ScenarioResult
    scenarios: list[ScenarioResult]
    num_vertices: int
    num_samples: int
    seed: int
    tolerances: dict[str, float]

    @property
    def worst(self) -> ScenarioResult:
        """The scenario with the largest worst norm (first of ties)."""
        return max(self.scenarios, key=lambda s: s.worst_norm)

    @property
    def num_unstable(self) -> int:
        """How many scenarios are unstable at some point."""
        return sum(1 for s in self.scenarios if not s.stable)

    @property
    def all_meet(self) -> bool | None:
        """Every scenario meets ``gamma0_failed`` (None without one)."""
        if self.gamma0_failed is None:
            return None
        return all(bool(s.meets) for s in self.scenarios)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {
            "norm": self.norm,
            "gamma0": self.gamma0,
            "gamma0_failed": self.gamma0_failed,
            "k": self.k,
            "actuators": list(self.actuators),
            "gain_source": self.gain_source,
            "nominal": self.nominal.to_dict(),
            "scenarios": [s.to_dict() for s in self.scenarios],
            "num_vertices": self.num_vertices,
            "num_samples": self.num_samples,
            "seed": self.seed,
            "tolerances": dict(self.tolerances),
        }

    def table(self) -> str:
        """The analysis as a plain-text table (0-based actuators)."""
        label = _LABEL[self.norm]
        g1 = self.gamma0_failed
        head = (
            f"Failures of up to {self.k} of the actuators {self.actuators} "
            f"({label}, gamma0 = {self.gamma0:g}"
            + ("" if g1 is None else f", gamma0_failed = {g1:g}") + ")"
        )
        tol = self.tolerances
        where = (
            f"at {self.num_vertices} vertices and {self.num_samples} "
            f"samples (seed {self.seed})" if self.num_vertices > 1
            or self.num_samples else "at the model's one point (LTI)")
        how = (
            f"  {where}, the gain: {self.gain_source}; "
            f"stable: max Re eig < -{tol['stability_rtol']:.0e} ||Acl||; "
            + ("H-infinity by Hamiltonian bisection (rtol "
               f"{tol['hinf_rtol']:.0e})" if self.norm == "hinf" else
               "H2 by the Lyapunov equation")
            + (f"; meets: <= gamma0_failed (1 + {tol['norm_rtol']:.0e})"
               if g1 is not None else "")
        )
        rows = [("failed", f"worst {label}", "/ gamma0", "stable",
                 "meets", "worst at")]
        for s in [self.nominal, *self.scenarios]:
            rows.append((
                "none" if not s.failed else ",".join(map(str, s.failed)),
                _num(s.worst_norm),
                _num(s.worst_norm / self.gamma0),
                "yes" if s.stable else f"NO ({s.num_unstable} pts)",
                "-" if s.meets is None else ("yes" if s.meets else "NO"),
                s.worst_where or "-",
            ))
        widths = [max(len(r[c]) for r in rows) for c in range(5)]
        lines = [head, how]
        for r in rows:
            lines.append("  " + "  ".join(
                r[c].rjust(widths[c]) if c in (1, 2) else r[c].ljust(
                    widths[c]) for c in range(5)) + "  " + r[5])
        w = self.worst
        lines.append(
            f"  worst single scenario: {','.join(map(str, w.failed))} "
            f"({_num(w.worst_norm)}, {_num(w.worst_norm / self.gamma0)} x "
            f"gamma0); {self.num_unstable} of {len(self.scenarios)} "
            "unstable")
        return "\n".join(lines)


def _num(v: float) -> str:
    return f"{v:.4g}" if math.isfinite(v) else str(v)


# ------------------------------------------------------------- analysis --


def _tolerances(tolerances):
    tol = dict(DEFAULT_TOLERANCES)
    for key, v in (tolerances or {}).items():
        if key not in DEFAULT_TOLERANCES:
            raise InvalidArgumentError(
                f"tolerances has unknown key {key!r}; known: "
                f"{sorted(DEFAULT_TOLERANCES)}"
            )
        v = float(v)
        if not (math.isfinite(v) and v >= 0):
            raise InvalidArgumentError(
                f"tolerances[{key!r}] must be finite and >= 0, got {v}")
        tol[key] = v
    if not 0 < tol["hinf_rtol"] < 1:
        raise InvalidArgumentError("tolerances['hinf_rtol'] must be in (0, 1)")
    return tol


def _points(design, num_samples, seed):
    """The certificate's points: (vertices, samples)."""
    model = design.model
    cert = getattr(design, "certificate", None)
    margins = getattr(cert, "margins", None) or {}
    if num_samples is None:
        n = margins.get("num_samples", 64)
        num_samples = int(n) if isinstance(n, int) else 64
    if seed is None:
        seed = int(getattr(cert, "seed", 0) or 0)
    for name, v in (("num_samples", num_samples), ("seed", seed)):
        if isinstance(v, bool) or not isinstance(v, numbers.Integral) or (
                v < 0):
            raise InvalidArgumentError(
                f"{name} must be an integer >= 0, got {v!r}")
    p = model.num_params
    if p > MAX_VERTEX_PARAMS:
        vertices = adversarial_vertices(model, X=design.X, W=design.W,
                                        norm=design.norm, seed=seed)
    else:
        vertices = model.vertices()
    samples = (model.sample(int(num_samples), seed=int(seed))
               if p > 0 and num_samples else np.zeros((0, p)))
    return vertices, samples, int(seed)


class _Scenario:
    """Accumulates one scenario's worst values over the points."""

    def __init__(self, failed, survivors):
        self.failed = failed
        self.survivors = survivors
        self.worst = -math.inf
        self.worst_k: int | None = None
        self.max_re = -math.inf
        self.unstable = 0
        self.max_rel_re = -math.inf  # max Re eig / ||A_F||
        self.act = dict.fromkeys(survivors, -math.inf)

    def result(self, points, num_vertices, bound, rel):
        k = self.worst_k
        rho = None if k is None else tuple(float(r) for r in points[k])
        where = None
        if k is not None and points.shape[1]:
            kind = "vertex" if k < num_vertices else "sample"
            where = f"{kind} rho = {np.round(points[k], 6).tolist()}"
        meets = None if bound is None else bool(
            self.worst <= bound * (1 + rel))
        return ScenarioResult(
            failed=self.failed, worst_norm=float(self.worst), worst_rho=rho,
            worst_where=where, stable=self.unstable == 0,
            max_real_part=float(self.max_re),
            max_relative_real_part=float(self.max_rel_re),
            num_unstable=self.unstable,
            actuator_h2={j: float(v) for j, v in self.act.items()},
            meets=meets)


def _evaluate(design, scenarios, points, tol, use_scenario_gain):
    """Runs the closed loop of every scenario at every point."""
    model, norm = design.model, design.norm
    act = list(design.actuators)
    stab_rtol, hinf_rtol = tol["stability_rtol"], tol["hinf_rtol"]
    accs = [_Scenario(f, [j for j in act if j not in f]) for f in scenarios]
    nx = model.nx
    for k, rho in enumerate(points):
        m = model.evaluate(rho)
        K_nom = np.asarray(design.gain(rho), dtype=float)
        for acc in accs:
            if use_scenario_gain and acc.failed:
                K = np.asarray(design.scenario_gain(acc.failed, rho),
                               dtype=float)
            else:
                K = K_nom
            Acl, Bw, Ccl, Dw = failed_closed_loop(m, K, acc.failed)
            re = (float(np.max(np.linalg.eigvals(Acl).real)) if nx
                  else -math.inf)
            acc.max_re = max(acc.max_re, re)
            scale = float(np.linalg.norm(Acl, 2)) if nx else 0.0
            stable = re < -stab_rtol * scale
            acc.max_rel_re = max(acc.max_rel_re, re / scale if scale > 0
                                 else re)
            if not stable:
                acc.unstable += 1
                perf = math.inf
            elif norm == "hinf":
                perf = hinf_norm(Acl, Bw, Ccl, Dw, rtol=hinf_rtol)
            else:
                perf = h2_norm(Acl, Bw, Ccl, Dw)
            if perf > acc.worst:
                acc.worst, acc.worst_k = perf, k
            for j in acc.survivors:
                v = (h2_norm(Acl, Bw, K[j:j + 1, :]) if stable
                     else math.inf)
                acc.act[j] = max(acc.act[j], v)
    return accs


def _check_design(design):
    model = getattr(design, "model", None)
    if not isinstance(model, AffineLpvModel):
        raise InvalidArgumentError(
            "design must have a model (an AffineLpvModel) and gain(rho), "
            f"got {type(design).__name__}"
        )
    validate_norm(getattr(design, "norm", None), name="design.norm")
    gamma0 = float(design.gamma0)
    if not (math.isfinite(gamma0) and gamma0 > 0):
        raise InvalidArgumentError(
            f"design.gamma0 must be positive and finite, got {gamma0}")
    return validate_actuators(design.actuators, model.nu,
                              name="design.actuators"), gamma0


def analyze_failures(
    design: FailureDesign,
    *,
    k: int = 1,
    gamma0_failed: float | None = None,
    num_samples: int | None = None,
    seed: int | None = None,
    tolerances: Mapping[str, float] | None = None,
) -> FailureAnalysis:
    """The closed-loop norm of a design under every failure of up to ``k``
    of its active actuators.

    Parameters
    ----------
    design : SparseDesign
        Any design (:class:`FailureDesign`). When it has
        ``scenario_gain(failed, rho)`` that gain acts under each failure;
        otherwise the nominal ``gain(rho)`` (whose failed rows reach
        nothing: the columns of ``Bu`` and ``Du`` are removed).
    k : int
        Failures of up to ``k`` actuators at once, ``1 <= k <=`` the
        number of active actuators.
    gamma0_failed : float, optional
        The bound each scenario is compared with (``>= design.gamma0``).
    num_samples, seed : int, optional
        The interior points (default: those of the design's certificate,
        else 64 and 0), besides the box's vertices.
    tolerances : dict, optional
        Overrides of the certificate's
        :data:`~drake_sparse.certify.certify.DEFAULT_TOLERANCES`
        (``stability_rtol``, ``hinf_rtol``, ``norm_rtol`` are used).

    Returns
    -------
    FailureAnalysis

    Raises
    ------
    InvalidArgumentError
        Before any work: a bad ``k`` (below 1, larger than the active
        set, not an integer), a ``gamma0_failed`` that is not a positive
        finite number or is below ``gamma0``, bad counts or tolerances.
    """
    act, gamma0 = _check_design(design)
    k = validate_failure_count(k, len(act))
    if gamma0_failed is not None:
        gamma0_failed = validate_gamma0_failed(gamma0_failed, gamma0)
    tol = _tolerances(tolerances)
    vertices, samples, seed = _points(design, num_samples, seed)
    points = np.vstack([vertices, samples])
    scenarios = [(), *failure_scenarios(act, k)]
    use = callable(getattr(design, "scenario_gain", None))
    accs = _evaluate(design, scenarios, points, tol, use)
    nv, rel = vertices.shape[0], tol["norm_rtol"]
    nominal = accs[0].result(points, nv, gamma0, rel)
    rows = [a.result(points, nv, gamma0_failed, rel) for a in accs[1:]]
    return FailureAnalysis(
        norm=design.norm, gamma0=gamma0, gamma0_failed=gamma0_failed, k=k,
        actuators=act, gain_source="scenario_gain" if use else "nominal",
        nominal=nominal, scenarios=rows, num_vertices=int(nv),
        num_samples=int(samples.shape[0]), seed=seed,
        tolerances={key: tol[key] for key in
                    ("stability_rtol", "hinf_rtol", "norm_rtol")},
    )


# ---------------------------------------------------------- certificate --


def failed_model(model: AffineLpvModel,
                 failed: Sequence[int]) -> AffineLpvModel:
    """``model`` with the columns ``failed`` of ``Bu`` and ``Du`` (every
    coefficient) set to zero: the plant under that failure."""
    d = model.to_dict()
    cols = list(failed)
    for key in ("Bu", "Du"):
        M = np.array(d[key], dtype=float)
        M[:, :, cols] = 0.0
        d[key] = M.tolist()
    return type(model).from_dict(d)


def _scenario_z(design, failed):
    """A passive H2 design's slack ``Z_F`` of the scenario, or None
    (``design.scenario_Z``: a callable, or a mapping keyed by the
    scenario tuple or its list)."""
    held = getattr(design, "scenario_Z", None)
    if held is None:
        return None
    if callable(held):
        return held(failed)
    if isinstance(held, Mapping):
        return held.get(tuple(failed))
    for entry in held:  # a list of {"failed": [...], "Z": ...}
        if isinstance(entry, Mapping) and tuple(
                entry.get("failed", ())) == tuple(failed):
            return entry.get("Z")
    return None


def _lmi_data(design, failed, mode, act):
    """``(X, W, Z, actuators)`` of the scenario's LMIs, or a reason."""
    if mode == "reconfigure":
        for c in getattr(design, "bank", None) or ():
            if tuple(c.failed) == tuple(failed):
                return (c.X, c.W, c.Z,
                        [j for j in act if j not in failed]), None
        return None, "the design's bank has no controller for it"
    for c in getattr(design, "scenario_lyapunov", None) or ():
        # A passive design with a Lyapunov matrix per scenario: its own
        # X_F and W_F = K X_F (the failed rows zero), the healthy gain.
        if tuple(c.failed) == tuple(failed):
            return (c.X, c.W, c.Z, [j for j in act if j not in failed]), None
    X, W = getattr(design, "X", None), getattr(design, "W", None)
    if X is None or W is None:
        return None, "the design has no X and W"
    if design.norm == "hinf":
        return (X, W, None, act), None
    # Theorem 2's slack Z is per scenario; a passive design that stores
    # one (scenario_Z) has it checked.
    Z = _scenario_z(design, failed)
    if Z is None:
        return None, "a passive H2 design stores no slack Z per scenario"
    return (X, W, Z, act), None


@dataclass
class FailureCertificate:
    """The per-scenario part of a tolerant design's certificate.

    Attributes
    ----------
    passed : bool
        Every check of every scenario passed (within its tolerance).
    failures : list of str
        One line per failed check.
    k, gamma0_failed, mode
        The failure specification checked (``mode``: ``"passive"`` or
        ``"reconfigure"``).
    scenarios : list of tuple of int
        The scenarios checked (every failure of up to ``k`` actuators).
    checks : list of dict
        :func:`~drake_sparse.certify.certificate.check_record` records,
        each named ``"scenario [F]: ..."``.
    tolerances : dict
        The tolerances used.
    num_points : int
        Frozen points per scenario (vertices and samples).
    seed : int
        Seed of the samples.
    notes : list of str
        What was not checked and why (e.g. no LMI data for a scenario).
    worst_norm : dict
        ``{"F": worst closed-loop norm}`` per scenario (``"0,2"`` keys).
    """

    passed: bool
    failures: list[str]
    k: int
    gamma0_failed: float
    mode: str
    scenarios: list[tuple[int, ...]]
    checks: list[dict[str, Any]]
    tolerances: dict[str, float]
    num_points: int
    seed: int
    notes: list[str] = field(default_factory=list)
    worst_norm: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (non-finite values as strings)."""
        checks = []
        for c in self.checks:
            c = dict(c)
            for key in ("value", "threshold", "tolerance"):
                c[key] = _enc(c[key])
            checks.append(c)
        return {
            "passed": self.passed, "failures": list(self.failures),
            "k": self.k, "gamma0_failed": self.gamma0_failed,
            "mode": self.mode,
            "scenarios": [list(s) for s in self.scenarios],
            "checks": checks, "tolerances": dict(self.tolerances),
            "num_points": self.num_points, "seed": self.seed,
            "notes": list(self.notes),
            "worst_norm": {k: _enc(v) for k, v in self.worst_norm.items()},
        }

    def summary(self) -> str:
        """What was checked, in a few lines."""
        n_checks = len(self.checks)
        strict = sum(1 for c in self.checks if c["strict"])
        lmis = sum(1 for c in self.checks if ": LMI " in c["name"])
        tol = self.tolerances
        worst = max(self.worst_norm.values(), default=math.nan)
        return (
            f"Failure certificate: {'PASSED' if self.passed else 'FAILED'}"
            f" ({self.mode}, every failure of up to {self.k} actuators: "
            f"{len(self.scenarios)} scenarios x {self.num_points} frozen "
            f"rho; {n_checks} checks ({lmis} LMI), {strict} strict; worst "
            f"norm {_num(worst)} vs gamma0_failed = {self.gamma0_failed:g};"
            f" tolerances: LMIs {tol['lmi_rtol']:.0e} x scale, norms "
            f"{tol['norm_rtol']:.0e} relative, Hurwitz below "
            f"-{tol['stability_rtol']:.0e} ||Acl||)"
            + "".join(f"\n  note: {n}" for n in self.notes)
            + "".join(f"\n  {f}" for f in self.failures)
        )


def certify_failure_scenarios(
    design: FailureDesign,
    *,
    k: int,
    gamma0_failed: float,
    mode: str,
    gammas: Sequence[float] | None = None,
    num_samples: int | None = None,
    seed: int | None = None,
    tolerances: Mapping[str, float] | None = None,
) -> FailureCertificate:
    """Checks every failure scenario of a tolerant design, independently.

    By the same means as the nominal certificate, per scenario ``F`` (the
    plant with the columns ``F`` of ``Bu`` and ``Du`` removed,
    :func:`failed_model`), at the same frozen points:

    - the LMIs of Theorem 1 or 2 with ``gamma0_failed`` at the scenario's
      own variables, re-evaluated by
      :func:`~drake_sparse.certify.certify.certify_design`: the design's
      ``X``, ``W`` (passive: the scenario LMIs share them; H2 also needs
      the scenario's ``Z``, ``design.scenario_Z(F)``) or the bank's
      ``X_F``, ``W_F``, ``Z_F`` (reconfiguring), with the design's
      ``gamma_i``; recorded as ``"scenario [F]: LMI ..."``, ``X_F > 0`` and
      (H2) ``trace(Z_F) < gamma0_failed^2``;
    - the closed loop under the gain that acts (``scenario_gain(F, rho)``
      when the design has it): ``max Re eig(A_F) / ||A_F|| <
      -stability_rtol``, the performance norm ``< gamma0_failed`` and, for
      every surviving active actuator ``j``, ``||w -> u_j||_H2 <
      sqrt(gamma_j)`` (within ``norm_rtol``: the installed capacities hold
      in every scenario).

    A scenario whose LMI variables the design does not hold gets the
    closed-loop checks only, and a note says so.

    Parameters
    ----------
    design : SparseDesign
    k, gamma0_failed
        The failure specification.
    mode : {"passive", "reconfigure"}
        ``"reconfigure"`` reads the LMI variables of ``design.bank``.
    gammas : sequence of float, optional
        The per-actuator bounds (default ``design.gammas``).
    num_samples, seed, tolerances
        As for :func:`analyze_failures`.

    Returns
    -------
    FailureCertificate

    Raises
    ------
    InvalidArgumentError
        For bad ``k``, ``gamma0_failed``, ``mode`` (or a reconfiguring
        design without ``scenario_gain``), before any work.
    """
    if mode not in ("passive", "reconfigure"):
        raise InvalidArgumentError(
            f"mode must be 'passive' or 'reconfigure', got {mode!r}")
    if mode == "reconfigure" and not callable(
            getattr(design, "scenario_gain", None)):
        raise InvalidArgumentError(
            "mode 'reconfigure' needs design.scenario_gain(failed, rho)")
    act, gamma0 = _check_design(design)
    if gammas is None:
        gammas = getattr(design, "gammas", None)
    try:
        g = np.reshape(np.asarray(gammas, dtype=float), -1)
    except (TypeError, ValueError):
        g = np.full(0, np.nan)
    if g.shape != (design.model.nu,) or not np.all(np.isfinite(g)):
        raise InvalidArgumentError(
            f"gammas must be {design.model.nu} finite numbers")
    analysis = analyze_failures(
        design, k=k, gamma0_failed=gamma0_failed, num_samples=num_samples,
        seed=seed, tolerances=tolerances)
    tol = _tolerances(tolerances)
    rel = tol["norm_rtol"]
    g1 = float(analysis.gamma0_failed)  # type: ignore[arg-type]
    n_points = analysis.num_vertices + analysis.num_samples
    label = _LABEL[analysis.norm]
    checks: list[dict[str, Any]] = []
    failures: list[str] = []
    notes: list[str] = []
    for s in analysis.scenarios:
        tag = f"scenario {list(s.failed)}"
        data, why = _lmi_data(design, s.failed, mode, act)
        if data is None:
            notes.append(f"{tag}: LMIs not checked ({why}); closed loop "
                         "checked")
        else:
            X, W, Z, survivors = data
            cert = certify_design(
                failed_model(design.model, s.failed), norm=design.norm,
                gamma0=g1, X=X, W=W, gammas=g, Z=Z, actuators=survivors,
                num_samples=analysis.num_samples, seed=analysis.seed,
                tolerances=tol)
            for c in cert.checks:
                if c["name"].startswith(("LMI ", "X > 0", "trace(Z)")):
                    checks.append(dict(c, name=f"{tag}: {c['name']}"))
            failures += [f"{tag}: {f}" for f in cert.failures
                         if f.startswith(("LMI ", "X is not"))]
        checks.append(check_record(
            f"{tag}: closed loop Hurwitz: max Re eig(A_F) / ||A_F||",
            s.max_relative_real_part, "<", -tol["stability_rtol"], 0.0,
            num_points=n_points, num_not_strict=s.num_unstable))
        if not checks[-1]["passed"]:
            failures.append(
                f"{tag}: closed loop not Hurwitz at {s.num_unstable} of "
                f"{n_points} points (max real part {s.max_real_part:.3e})")
        checks.append(check_record(
            f"{tag}: {label} norm w -> z < gamma0_failed", s.worst_norm,
            "<", g1, rel * g1, where=s.worst_where, num_points=n_points))
        if not checks[-1]["passed"]:
            failures.append(
                f"{tag}: closed-loop {label} norm {s.worst_norm:.6g} > "
                f"gamma0_failed = {g1:.6g}"
                + (f" at {s.worst_where}" if s.worst_where else ""))
        for j, v in s.actuator_h2.items():
            bound = math.sqrt(max(float(g[j]), 0.0))
            checks.append(check_record(
                f"{tag}: H2 norm w -> u_{j} < sqrt(gamma_{j})", v, "<",
                bound, rel * bound, num_points=n_points))
            if not checks[-1]["passed"]:
                failures.append(
                    f"{tag}: H2 norm of w -> u_{j} is {v:.6g} > "
                    f"sqrt(gamma_{j}) = {bound:.6g}")
    return FailureCertificate(
        passed=not failures, failures=failures, k=analysis.k,
        gamma0_failed=g1, mode=mode,
        scenarios=[s.failed for s in analysis.scenarios], checks=checks,
        tolerances=tol, num_points=n_points, seed=analysis.seed,
        notes=notes,
        worst_norm={",".join(map(str, s.failed)): s.worst_norm
                    for s in analysis.scenarios})
