"""The package's vocabulary, defined once: norms, actuator sets, a spec.

- :data:`NORMS`: the performance norms, ``"hinf"`` (Theorem 1, the
  H-infinity norm of ``w -> z``) and ``"h2"`` (Theorem 2, the H2 norm).
- :func:`validate_norm` and :func:`validate_actuators`: the one check of a
  norm name and of a set of 0-based actuator indices, with one wording of
  the error.
- :class:`DesignSpec`: what a sparse design is asked to achieve (norm,
  ``gamma0``, ``gamma_ub``, scheduled or constant gain, candidate
  actuators, tolerance of actuator failures) and the reweighting knobs,
  validated in one place and passed whole instead of ``**kw`` dicts. A
  commented dataclass, so a YAML file loads into it with
  ``pydrake.common.yaml.yaml_load_typed``.
- :class:`FailureSpec` and :func:`failure_scenarios`: which actuator
  failures a design must tolerate (up to ``k`` at once, each scenario a
  sorted tuple of failed actuator indices) and with which bound.

Examples
--------
>>> validate_actuators([3, 1], nu=5)
[1, 3]
>>> validate_actuators([3, 1], nu=5, sort=False)
[3, 1]
>>> validate_actuators([1, 5], nu=5)  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
drake_sparse.common.errors.InvalidArgumentError: actuators must be 0-based...
>>> spec = DesignSpec(norm="h2", gamma0=0.5, gamma_ub=196.0)
>>> spec.validate()
>>> spec.reweighting_kwargs()["norm"]
'h2'
>>> DesignSpec(norm="hinfinity").validate()  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
drake_sparse.common.errors.InvalidArgumentError: DesignSpec.norm must be one...
>>> DesignSpec(gamma0=0.15, failures=1, gamma0_failed=0.3).failure_spec()
FailureSpec(k=1, gamma0_failed=0.3, mode='passive')
>>> list(failure_scenarios([0, 2, 3], 1))
[(0,), (2,), (3,)]
"""

import dataclasses
import itertools
import math
import numbers
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field, fields
from typing import Any, Literal

from drake_sparse.common.errors import InvalidArgumentError

__all__ = [
    "FAILURE_MODES",
    "MAX_DURATION",
    "NORMS",
    "DesignSpec",
    "FailureSpec",
    "Norm",
    "check_rate_bound_map",
    "failure_scenarios",
    "validate_actuators",
    "validate_duration",
    "validate_norm",
]

#: The performance norms: Theorem 1 (H-infinity) and Theorem 2 (H2).
NORMS: tuple[str, ...] = ("hinf", "h2")

#: A norm name, for type checkers.
Norm = Literal["hinf", "h2"]

#: How a design tolerates actuator failures: ``"passive"`` (one controller
#: that meets ``gamma0_failed`` with the failed actuators' forces zero) or
#: ``"reconfigure"`` (a bank: one controller per failure scenario, each
#: using only its healthy actuators). No failure tolerance is
#: ``DesignSpec.failures = 0`` (``SparseDesign.failures`` None: the mode
#: ``"none"`` of the shared contract).
FAILURE_MODES: tuple[str, ...] = ("passive", "reconfigure")

#: The longest simulated run accepted [s], by the study and the sweep: the
#: paper's runs are 60 s and a simulated second of the wing costs seconds
#: of wall time, so an hour is far beyond any useful run and a typo such as
#: ``1e9`` is refused instead of running for days.
MAX_DURATION: float = 3600.0


def validate_duration(
    value: Any, *, name: str = "duration", minimum: float = 0.0
) -> float:
    """Returns ``value`` as a float if it is a simulated time in seconds,
    finite, > 0, at least ``minimum`` and at most :data:`MAX_DURATION`.

    Raises
    ------
    ValueError
        Naming ``name`` and the accepted range.

    Examples
    --------
    >>> validate_duration(1e9, name="--duration")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    drake_sparse.common.errors.InvalidArgumentError: --duration must be at...
    """
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InvalidArgumentError(
            f"{name} must be a number of seconds, got {value!r}"
        ) from None
    if not (math.isfinite(v) and v > 0):
        raise InvalidArgumentError(
            f"{name} must be finite and > 0 s, got {v:g}"
        )
    if v < minimum:
        raise InvalidArgumentError(
            f"{name} must be >= {minimum:g} s, got {v:g}"
        )
    if v > MAX_DURATION:
        raise InvalidArgumentError(
            f"{name} must be at most {MAX_DURATION:g} s (one hour: "
            f"drake_sparse.common.spec.MAX_DURATION), got {v:g}"
        )
    return v


def validate_norm(norm: Any, *, name: str = "norm") -> str:
    """Returns ``norm`` if it is one of :data:`NORMS`.

    Raises
    ------
    ValueError
        ``"<name> must be one of ('hinf', 'h2'), got ..."``.
    """
    if not isinstance(norm, str) or norm not in NORMS:
        raise InvalidArgumentError(
            f"{name} must be one of {NORMS}, got {norm!r}"
        )
    return norm


def validate_actuators(
    actuators: Iterable[Any],
    nu: int | None,
    *,
    name: str = "actuators",
    sort: bool = True,
) -> list[int]:
    """Checks a set of 0-based actuator indices and returns it sorted.

    Parameters
    ----------
    actuators : iterable of int
        Integers (numpy integers and integral floats such as ``2.0`` from a
        JSON file are accepted; booleans, fractions and strings are not).
    nu : int or None
        Number of actuators; every index must be in ``[0, nu)`` (None: no
        upper bound, e.g. before the model is known).
    name : str
        The argument's name in the error.
    sort : bool
        Return the indices sorted (a set), or in the given order (a
        selection, e.g. columns to keep).

    Returns
    -------
    list of int
        Distinct; sorted unless ``sort`` is false.

    Raises
    ------
    ValueError
        Naming ``name``: not a sequence of integers, an index out of range
        (a 1-based index shows up here), or a repeated index.
    """
    try:
        items = list(actuators)
    except TypeError:
        raise InvalidArgumentError(
            f"{name} must be a sequence of 0-based ints, got {actuators!r}"
        ) from None
    out = []
    for i in items:
        integral = isinstance(i, numbers.Integral) or (
            isinstance(i, numbers.Real) and float(i).is_integer()
        )
        if isinstance(i, bool) or not integral:
            raise InvalidArgumentError(
                f"{name} must be a sequence of 0-based ints, got {items!r}"
            )
        out.append(int(i))
    if any(i < 0 or (nu is not None and i >= nu) for i in out):
        raise InvalidArgumentError(
            f"{name} must be 0-based indices below nu = {nu}, got {out}"
        )
    if len(set(out)) != len(out):
        raise InvalidArgumentError(f"{name} has repeated entries: {out}")
    return sorted(out) if sort else out


def _positive(
    name: str, value: Any, *, allow_inf: bool = False, allow_zero: bool = False
) -> None:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InvalidArgumentError(
            f"DesignSpec.{name} must be a number, got {value!r}"
        )
    v = float(value)
    ok = v >= 0.0 if allow_zero else v > 0.0
    if not (ok and (allow_inf or math.isfinite(v))):
        rel = ">= 0" if allow_zero else "> 0"
        bound = f"{rel} (inf allowed)" if allow_inf else f"finite and {rel}"
        raise InvalidArgumentError(
            f"DesignSpec.{name} must be {bound}, got {value!r}"
        )


def check_rate_bound_map(value: Any, *,
                         name: str = "rate_bounds") -> dict[str, float]:
    """Validates rate bounds by parameter name: a mapping of names to
    numbers ``>= 0`` (``inf``: unbounded); None is no bound.

    Parameters
    ----------
    value : mapping or None
    name : str, optional
        The argument's name in the error message.

    Returns
    -------
    dict
        ``{name: float}`` (empty for None).

    Raises
    ------
    InvalidArgumentError
        In one line naming ``name`` and the entry.

    Examples
    --------
    >>> check_rate_bound_map({"airspeed": 2})
    {'airspeed': 2.0}
    >>> check_rate_bound_map({"airspeed": float("nan")})  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    drake_sparse.common.errors.InvalidArgumentError: rate_bounds['airspeed']...
    """
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise InvalidArgumentError(
            f"{name} must map parameter names to numbers >= 0 (inf: "
            f"unbounded), got {value!r}")
    out = {}
    for key, v in value.items():
        if not isinstance(key, str) or not key:
            raise InvalidArgumentError(
                f"{name}: keys must be parameter names, got {key!r}")
        ok = (isinstance(v, numbers.Real) and not isinstance(v, bool)
              and float(v) >= 0)  # (False for NaN)
        if not ok:
            raise InvalidArgumentError(
                f"{name}[{key!r}] must be a number >= 0 (inf: unbounded), "
                f"got {v!r}")
        out[key] = float(v)
    return out


def _integer(name: str, value: Any, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(
        value, numbers.Integral
    ) or value < minimum:
        raise InvalidArgumentError(
            f"DesignSpec.{name} must be an integer >= {minimum}, "
            f"got {value!r}"
        )


def _check_failure_count(name: str, k: Any, actuators: Any) -> int:
    if isinstance(k, bool) or not isinstance(k, numbers.Integral) or \
            int(k) < 1:
        raise InvalidArgumentError(
            f"{name} must be an integer >= 1 (failures at once), got {k!r}"
        )
    k = int(k)
    if actuators is not None:
        n = len(list(actuators))
        if k > n - 1:
            raise InvalidArgumentError(
                f"{name} = {k} must be at most {n - 1}: one less than the "
                f"{n} actuators it applies to (a design needs at least one "
                "working actuator)"
            )
    return k


def _check_gamma0_failed(name: str, value: Any, gamma0: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or \
            not (math.isfinite(float(value)) and float(value) > 0):
        raise InvalidArgumentError(
            f"{name} must be finite and > 0, got {value!r}"
        )
    if gamma0 is not None and float(value) < float(gamma0):
        raise InvalidArgumentError(
            f"{name} = {float(value):g} must be >= gamma0 = "
            f"{float(gamma0):g} (a failure cannot improve on the healthy "
            "bound)"
        )
    return float(value)


def _check_failure_mode(name: str, mode: Any) -> str:
    if not isinstance(mode, str) or mode not in FAILURE_MODES:
        raise InvalidArgumentError(
            f"{name} must be one of {FAILURE_MODES}, got {mode!r}"
        )
    return mode


@dataclass(frozen=True)
class FailureSpec:
    """The actuator failures a design tolerates (issue 19).

    A failure of actuator ``i`` means ``u_i = 0`` whatever the controller
    commands, from then on; the scenarios are the sets of up to ``k``
    failed actuators among the design's active ones
    (:func:`failure_scenarios`). Under every scenario the closed loop must
    meet ``gamma0_failed`` (the healthy one still meets ``gamma0``).

    Attributes
    ----------
    k : int
        The most actuators failed at once (>= 1; at most one less than the
        number of active actuators, checked where that set is known).
    gamma0_failed : float
        The performance bound under failure, ``>= gamma0``, finite.
    mode : {"passive", "reconfigure"}
        One controller for all scenarios, or a bank with one controller per
        scenario (:data:`FAILURE_MODES`).
    lyapunov : dict or None
        Passive only: the Lyapunov matrix of the healthy loop (key ``()``)
        and of each scenario, held fixed by the passive problem
        (:mod:`drake_sparse.lmi.passive`); None: one common ``X``. Not part
        of the specification (not compared, not in :meth:`to_dict`).

    Examples
    --------
    >>> FailureSpec(k=1, gamma0_failed=0.3).validate(gamma0=0.15,
    ...                                             actuators=[0, 2])
    >>> FailureSpec(k=2, gamma0_failed=0.3).validate(actuators=[0, 2])
    ... # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    drake_sparse.common.errors.InvalidArgumentError: FailureSpec.k = 2 must...
    """

    k: int = 1
    gamma0_failed: float = 0.3
    mode: str = "passive"
    lyapunov: Mapping[tuple[int, ...], Any] | None = field(
        default=None, compare=False, hash=False, repr=False)

    def validate(self, *, gamma0: float | None = None,
                 actuators: Iterable[int] | None = None) -> None:
        """Checks the fields (and against ``gamma0`` and ``actuators``).

        Parameters
        ----------
        gamma0 : float, optional
            The healthy bound (``gamma0_failed >= gamma0``).
        actuators : iterable of int, optional
            The actuators the failures are among (``k <= len - 1``).

        Raises
        ------
        InvalidArgumentError
            One line naming the field.
        """
        _check_failure_count("FailureSpec.k", self.k, actuators)
        _check_gamma0_failed("FailureSpec.gamma0_failed",
                             self.gamma0_failed, gamma0)
        _check_failure_mode("FailureSpec.mode", self.mode)

    def to_dict(self) -> dict[str, Any]:
        """``{"k", "gamma0_failed", "mode"}``, JSON-ready."""
        return {"k": int(self.k), "gamma0_failed": float(self.gamma0_failed),
                "mode": self.mode}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "FailureSpec":
        """Inverse of :meth:`to_dict` (validated on its own).

        Raises
        ------
        InvalidArgumentError
            For a missing key or a bad value.
        """
        if not isinstance(d, Mapping) or set(d) != {
                "k", "gamma0_failed", "mode"}:
            raise InvalidArgumentError(
                "a failure specification must be an object with the keys "
                "'k', 'gamma0_failed', 'mode'"
            )
        out = cls(k=d["k"], gamma0_failed=d["gamma0_failed"], mode=d["mode"])
        out.validate()
        return out


def failure_scenarios(actuators: Iterable[int], k: int,
                      ) -> Iterator[tuple[int, ...]]:
    """The failure scenarios of up to ``k`` of ``actuators``, lazily.

    Parameters
    ----------
    actuators : iterable of int
        The actuators that can fail (a design's active set: failing a
        pruned actuator changes nothing).
    k : int
        The most failed at once (>= 0).

    Yields
    ------
    tuple of int
        Each scenario, a sorted tuple of failed actuator indices, by size
        then lexicographically; ``sum_{j=1..k} C(n, j)`` of them (``n``
        for ``k = 1``). The healthy case ``()`` is not among them.
    """
    act = sorted(int(i) for i in actuators)
    for size in range(1, int(k) + 1):
        yield from itertools.combinations(act, size)


#: The fields of :class:`DesignSpec` that are not keyword arguments of
#: ``design_sparse_actuators`` (it starts from every actuator).
_NOT_REWEIGHTING = ("actuators",)


@dataclass
class DesignSpec:
    """What a sparse design must achieve, and how the search runs.

    The one specification object, with the one set of defaults: field
    names (and defaults) are the keyword arguments of
    :func:`drake_sparse.sparsity.reweighting.design_sparse_actuators`, which
    takes a ``DesignSpec`` whole, and of
    :func:`drake_sparse.lmi.synthesis.solve_sparse_lmi` (:meth:`lmi_kwargs`).
    """

    # Performance norm: "hinf" (Theorem 1) or "h2" (Theorem 2).
    norm: str = "hinf"
    # Performance bound ||G_{w->z}|| < gamma0 (the paper's 0.15 for
    # H-infinity on the wing) [-].
    gamma0: float = 0.15
    # Upper bound on every actuator's gamma_i (the paper's 14**2); inf for
    # no bound.
    gamma_ub: float = math.inf
    # Scheduled gain K(rho) (true) or one constant gain (false).
    scheduled: bool = True
    # Candidate actuators (0-based); None for all of the model's.
    actuators: list[int] | None = None
    # Reweighting: the final eps of alpha_i = 1 / (eps + gamma_i) (Candes,
    # Wakin, Boyd 2008).
    eps: float = 1e-3
    # Reweighting: cap on the number of solves, the first included.
    max_iterations: int = 30
    # Reweighting: tolerance on the relative change of Gamma.
    tol: float = 1e-3
    # Actuators with gamma_i <= prune_threshold are removed.
    prune_threshold: float = 1e-3
    # Conic solver by name ("clarabel", "mosek", "scs", ...), or "auto"
    # (by formulation and norm).
    solver: str = "auto"
    # Reweighting: the first reweighting's eps (None: eps, no schedule).
    eps_start: float | None = None
    # Reweighting: eps_{k+1} = max(eps, eps_decay * eps_k), in (0, 1].
    eps_decay: float = 0.1
    # The "settled" stop: solves with the set unchanged.
    patience: int = 3
    # The "settled" stop: solves ahead of the constant-rate projection.
    horizon: int = 20
    # Falling gamma_i at most confirm_falling * prune_threshold are tried
    # for removal by one minimum-gamma0 solve (0: never).
    confirm_falling: float = 100.0
    # Options passed to the conic solver (None: the formulation's).
    solver_options: dict[str, Any] | None = None
    # Certificate: random frozen rho checked besides the vertices.
    num_samples: int = 64
    # Certificate: seed of those samples.
    seed: int = 0
    # LMI form: "vertices", "multiplier", "cuts" (vertex generation) or
    # "auto".
    formulation: str = "vertices"
    # design_sparse_actuators, after the reweighting: drop every actuator
    # the set can do without (the polish, one minimum-gamma0 solve per
    # actuator; drake_sparse.sparsity.polish).
    polish: bool = True
    # design_sparse_actuators, last: the exact minimum set (the pruned
    # subset search of drake_sparse.sparsity.subset_search), where it is
    # affordable (exact_max_candidates, exact_time_budget); else the
    # polished set is kept with a warning that a smaller set may exist.
    exact: bool = True
    # The exact search runs only for a model with at most this many
    # candidate actuators (at most 10: 2**10 sets).
    exact_max_candidates: int = 10
    # ... and only when its predicted time is within this budget [s]: the
    # sets that may need a solve (those not containing the polished set,
    # 2**nu - 2**(nu - k)) times the mean reweighting solve time; the
    # search also stops, inconclusive, once it has run this long.
    exact_time_budget: float = 300.0
    # Failure tolerance (issue 19): the most actuators failed at once that
    # the design tolerates (0: none, today's design).
    failures: int = 0
    # The performance bound under failure, >= gamma0 (None: gamma0).
    gamma0_failed: float | None = None
    # "passive" (one controller) or "reconfigure" (a bank of controllers,
    # one per failure scenario); used when failures >= 1.
    failure_mode: str = "passive"
    # Rate bounds |d rho_j/dt| <= nu_j by parameter name (the model's
    # parameter_names; [1/s] in the parameter's units), for a
    # parameter-dependent Lyapunov matrix X(rho) = X_0 + sum_j rho_j X_j
    # (drake_sparse.lmi.pdlf; docs/lpv.md); inf: unbounded. Parameters not
    # named keep the model's own bound; None or {} (default): the model's
    # bounds, unbounded unless it states them (one constant X).
    rate_bounds: dict[str, float] | None = None

    def validate(self, nu: int | None = None) -> None:
        """Checks every field (and the actuators against ``nu`` if given).

        Parameters
        ----------
        nu : int or None, optional
            The model's number of actuators (None: not known yet).

        Raises
        ------
        ValueError
            Naming the first field that is out of range.
        """
        validate_norm(self.norm, name="DesignSpec.norm")
        _positive("gamma0", self.gamma0)
        _positive("gamma_ub", self.gamma_ub, allow_inf=True)
        if not isinstance(self.scheduled, bool):
            raise InvalidArgumentError(
                f"DesignSpec.scheduled must be true or false, got "
                f"{self.scheduled!r}"
            )
        if self.actuators is not None:
            validate_actuators(
                self.actuators, nu, name="DesignSpec.actuators"
            )
        _positive("eps", self.eps)
        if self.eps_start is not None:
            _positive("eps_start", self.eps_start)
        _positive("eps_decay", self.eps_decay)
        if self.eps_decay > 1:
            raise InvalidArgumentError(
                f"DesignSpec.eps_decay must be in (0, 1], got "
                f"{self.eps_decay!r}"
            )
        _integer("max_iterations", self.max_iterations, 1)
        _positive("tol", self.tol)
        _positive("prune_threshold", self.prune_threshold, allow_zero=True)
        _integer("patience", self.patience, 1)
        _integer("horizon", self.horizon, 1)
        _positive("confirm_falling", self.confirm_falling, allow_zero=True)
        if not isinstance(self.solver, str) or not self.solver:
            raise InvalidArgumentError(
                f"DesignSpec.solver must be a solver name, got {self.solver!r}"
            )
        if self.formulation not in ("vertices", "multiplier", "cuts",
                                    "auto"):
            raise InvalidArgumentError(
                "DesignSpec.formulation must be one of ('vertices', "
                f"'multiplier', 'cuts', 'auto'), got {self.formulation!r}"
            )
        _integer("num_samples", self.num_samples, 0)
        for name in ("polish", "exact"):
            if not isinstance(getattr(self, name), bool):
                raise InvalidArgumentError(
                    f"DesignSpec.{name} must be true or false, got "
                    f"{getattr(self, name)!r}"
                )
        _integer("exact_max_candidates", self.exact_max_candidates, 0)
        if self.exact_max_candidates > 10:
            raise InvalidArgumentError(
                "DesignSpec.exact_max_candidates must be at most 10 (the "
                "exact search's 2**10 sets), got "
                f"{self.exact_max_candidates!r}"
            )
        _positive("exact_time_budget", self.exact_time_budget,
                  allow_inf=True)
        _integer("failures", self.failures, 0)
        if self.failures:
            _check_failure_count("DesignSpec.failures", self.failures,
                                 self.actuators)
        if self.gamma0_failed is not None:
            _check_gamma0_failed("DesignSpec.gamma0_failed",
                                 self.gamma0_failed, self.gamma0)
        _check_failure_mode("DesignSpec.failure_mode", self.failure_mode)
        check_rate_bound_map(self.rate_bounds, name="DesignSpec.rate_bounds")
        if self.seed is not None and (
            isinstance(self.seed, bool)
            or not isinstance(self.seed, numbers.Integral)
        ):
            raise InvalidArgumentError(
                f"DesignSpec.seed must be an integer, got {self.seed!r}"
            )

    def model_with_rate_bounds(self, model: Any) -> Any:
        """``model`` with :attr:`rate_bounds` applied (by parameter name;
        the model itself when there are none).

        Parameters
        ----------
        model : AffineLpvModel

        Returns
        -------
        AffineLpvModel

        Raises
        ------
        InvalidArgumentError
            In one line, for a bad value or a name that is not one of the
            model's parameters.

        Examples
        --------
        >>> from drake_sparse.wing.lpv import wing_lpv_model
        >>> from drake_sparse.wing.plant import WingParams
        >>> m = wing_lpv_model(WingParams(num_bars=2))
        >>> m.parameter_names
        ('rho_0 = q_0^2', 'rho_1 = q_1^2')
        >>> spec = DesignSpec(rate_bounds={"rho_1 = q_1^2": 0.5})
        >>> spec.model_with_rate_bounds(m).rate_bounds.tolist()
        [inf, 0.5]
        >>> try:
        ...     DesignSpec(rate_bounds={"rho_2": 0.5}).model_with_rate_bounds(m)
        ... except InvalidArgumentError as e:
        ...     print(str(e).split(" (")[0])
        DesignSpec.rate_bounds: 'rho_2' is not a parameter of the model
        """
        bounds = check_rate_bound_map(self.rate_bounds,
                                      name="DesignSpec.rate_bounds")
        if not bounds:
            return model
        names = list(model.parameter_names)
        nu = [float(v) for v in model.rate_bounds]
        for key, value in bounds.items():
            if key not in names:
                raise InvalidArgumentError(
                    f"DesignSpec.rate_bounds: {key!r} is not a parameter "
                    f"of the model (parameters: {names})")
            nu[names.index(key)] = value
        return model.with_scheduling(rate_bounds=nu)

    def failure_spec(self) -> FailureSpec | None:
        """The failures to tolerate, or None for ``failures = 0``.

        ``gamma0_failed`` None stands for ``gamma0``.

        Raises
        ------
        InvalidArgumentError
            For an invalid field.
        """
        self.validate()
        if not self.failures:
            return None
        g = self.gamma0 if self.gamma0_failed is None else self.gamma0_failed
        return FailureSpec(k=int(self.failures), gamma0_failed=float(g),
                           mode=self.failure_mode)

    def reweighting_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``design_sparse_actuators`` (validated).

        Every field but ``actuators`` (``design_sparse_actuators`` takes the
        spec itself too: ``design_sparse_actuators(model, spec)``).

        Raises
        ------
        ValueError
            For an invalid field, or ``actuators`` set.
        """
        self.validate()
        if self.actuators is not None:
            raise InvalidArgumentError(
                "DesignSpec.actuators: design_sparse_actuators starts from "
                "every actuator of the model; select candidates with "
                "model.select_actuators(...)"
            )
        out = {
            f.name: getattr(self, f.name)
            for f in fields(self)
            if f.name not in _NOT_REWEIGHTING
        }
        for name in ("gamma0", "gamma_ub", "eps", "tol", "prune_threshold",
                     "eps_decay", "confirm_falling"):
            out[name] = float(out[name])
        if out["eps_start"] is not None:
            out["eps_start"] = float(out["eps_start"])
        out["max_iterations"] = int(out["max_iterations"])
        return out

    def lmi_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``solve_sparse_lmi`` (validated)."""
        self.validate()
        return dict(
            norm=self.norm,
            gamma0=float(self.gamma0),
            gamma_ub=float(self.gamma_ub),
            actuators=self.actuators,
            scheduled=self.scheduled,
            solver=self.solver,
            solver_options=self.solver_options,
            formulation=self.formulation,
        )

    def replace(self, **changes: Any) -> "DesignSpec":
        """A copy with ``changes`` (field names) applied, not validated.

        Raises
        ------
        TypeError
            Naming a keyword that is not a field.
        """
        names = {f.name for f in fields(self)}
        unknown = sorted(set(changes) - names)
        if unknown:
            raise TypeError(
                f"DesignSpec has no field {unknown[0]!r} (fields: "
                f"{', '.join(sorted(names))})"
            )
        return dataclasses.replace(self, **changes)
