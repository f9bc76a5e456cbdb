"""A sweep's grid and settings, and the keys of its points.

:class:`SweepConfig` is what ``drake-sparse sweep`` runs
(:func:`drake_sparse.workflows.sweep.run_sweep`); :func:`parse_values` reads its
lists of numbers from the command line. The keys name a point (and its
design file) and a group (one exact search) in ``sweep.json``; the
fingerprint is what an earlier output must match to be resumed.
"""

import dataclasses
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from drake_sparse.common.errors import InvalidArgumentError
from drake_sparse.common.spec import (
    FAILURE_MODES,
    NORMS,
    FailureSpec,
    check_rate_bound_map,
)
from drake_sparse.wing.lpv import wing_parameter_names

__all__ = ["MAX_SWEEP_POINTS", "PLANT_MODEL", "PlantConfig", "SweepConfig",
           "check_seed", "parse_values", "solver_names"]

MODELS = ("lti", "lpv")

#: The name of the one design model of a sweep or study on a plant of
#: your own (in point keys and file names: ``model_hinf_ub14_g0p15``).
PLANT_MODEL = "model"

#: The most points of a sweep (and of one list of values): each point is a
#: design and a simulation, so 10,000 is already days of work; a larger
#: grid is a typo (``0.1:0.5:1000000000``) refused before it is expanded.
MAX_SWEEP_POINTS = 10_000

#: Solver names a sweep takes besides those installed here
#: (:func:`drake_sparse.solvers.registry.available_solvers`).
_SOLVER_ALIASES = ("default", "auto")

#: Seeds are 32-bit (Drake's RandomGenerator).
_MAX_SEED = 2**32 - 1


def solver_names() -> list[str]:
    """The ``solver`` values a sweep accepts.

    Returns
    -------
    list of str
        ``"default"`` (the project's default), ``"auto"`` and the solvers
        installed here
        (:func:`drake_sparse.solvers.registry.available_solvers`).
    """
    from drake_sparse.solvers.registry import available_solvers

    return [*_SOLVER_ALIASES, *available_solvers()]


def check_seed(seed: object, name: str = "seed") -> int:
    """``seed`` as an int, or a ValueError naming ``name``.

    Parameters
    ----------
    seed : object
        An integer in ``[0, 2**32 - 1]`` (a bool or a fractional number is
        refused).
    name : str
        The argument's name, for the message.

    Returns
    -------
    int
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or (
            not 0 <= seed <= _MAX_SEED):
        raise InvalidArgumentError(
            f"{name} must be an integer from 0 to {_MAX_SEED}, got {seed!r}")
    return int(seed)


@dataclass
class PlantConfig:
    """Which plant a sweep or a study designs for.

    Empty (the default): the paper's flexible wing, described by the
    config's wing fields (``num_bars``, ``max_angle``, ``models``; the
    study's ``wing`` and ``weights``). A model file: that plant, as the
    file gives it (docs/file-formats.md, "LPV model file"), designed as
    one model (:data:`PLANT_MODEL`); the wing's fields do not apply. The
    Python API also takes the plant itself
    (:func:`drake_sparse.workflows.plant.plant_model`: a model or a Drake
    System).
    """

    # Path of an LPV model file (.json or .npz); "" for the wing.
    model_file: str = ""

    def validate(self) -> None:
        """Raises ValueError for a model file that is not a file."""
        if not isinstance(self.model_file, str):
            raise InvalidArgumentError(
                f"plant.model_file must be a path, got {self.model_file!r}")
        if self.model_file and not os.path.isfile(self.model_file):
            raise InvalidArgumentError(
                f"plant.model_file: no model file {self.model_file!r}")


@dataclass
class SweepConfig:
    """A sweep's grid and settings (the command line's arguments)."""

    # Design models: "lti" (k2 = 0) and/or "lpv" (rho_j = q_j^2).
    models: list[str] = field(default_factory=lambda: ["lti"])
    # Norms: "hinf" (Theorem 1) and/or "h2" (Theorem 2).
    norms: list[str] = field(default_factory=lambda: ["hinf", "h2"])
    # Performance bounds gamma0 on w -> z.
    gamma0: list[float] = field(
        default_factory=lambda: [0.07, 0.1, 0.15, 0.2, 0.3, 0.5])
    # Actuator limits sqrt(gamma_UB).
    sqrt_gamma_ub: list[float] = field(default_factory=lambda: [8.0, 14.0])
    # Number of bars (candidate actuators) of the wing.
    num_bars: int = 5
    # Largest joint angle of the LPV box [rad].
    max_angle: float = 0.5
    # Scheduled W(rho) (True) or one constant W.
    scheduled: bool = True
    # Run the exact minimum search (nu <= 10).
    exact: bool = True
    # SDP solver by name; "default": the project's default
    # (drake_sparse.sparsity.subset_search.default_solver).
    solver: str = "default"
    # Frozen-rho samples per certificate.
    certificate_samples: int = 16
    # Simulated time of the short nonlinear run for the peak control [s].
    duration: float = 5.0
    # Noise seed of that run.
    seed: int = 0
    # The plant (default: the wing of the fields above).
    plant: PlantConfig = field(default_factory=PlantConfig)
    # Rate bounds |d rho_j/dt| <= nu_j [1/s] of the LPV designs by
    # parameter name (the wing's "rho_j = q_j^2"): a parameter-dependent
    # X(rho) (DesignSpec.rate_bounds, docs/lpv.md). Empty (default): one
    # constant X.
    rate_bounds: dict[str, float] = field(default_factory=dict)
    # Failure tolerance (issue 19, docs/failures.md): every point's design
    # tolerates the failure of up to this many actuators at once; 0 (the
    # default): none, the nominal sweep.
    failures: int = 0
    # The bound on w -> z under each failure, one value for the whole grid
    # (>= every gamma0 of it, so that one exact search answers every
    # gamma0); required with failures >= 1.
    gamma0_failed: float | None = None
    # How the designs tolerate failures: "passive" (one controller) or
    # "reconfigure" (a bank, one controller per failure scenario).
    failure_mode: str = "passive"

    def validate(self) -> None:
        """Raises ValueError naming the first field out of range.

        Every setting is checked here, so that a sweep with a bad one
        stops before it creates its output folder.
        """
        for name, allowed in (("models", MODELS), ("norms", NORMS)):
            v = getattr(self, name)
            if not v or any(x not in allowed for x in v) or len(set(v)) < len(
                    v):
                raise InvalidArgumentError(
                    f"{name} must be distinct values among {list(allowed)}, "
                    f"got {v}")
        for name in ("gamma0", "sqrt_gamma_ub"):
            v = getattr(self, name)
            if not v or any(not (math.isfinite(x) and x > 0) for x in v):
                raise InvalidArgumentError(
                    f"{name} must be positive finite numbers, got {v}")
            if len(set(v)) < len(v):
                raise InvalidArgumentError(f"{name} has repeated values: {v}")
        count = (len(self.models) * len(self.norms)
                 * len(self.sqrt_gamma_ub) * len(self.gamma0))
        if count > MAX_SWEEP_POINTS:
            raise InvalidArgumentError(
                f"the grid models x norms x sqrt_gamma_ub x gamma0 has "
                f"{count:,} points, more than the {MAX_SWEEP_POINTS:,} a "
                "sweep runs")
        if not (isinstance(self.num_bars, int) and self.num_bars >= 1):
            raise InvalidArgumentError(
                f"num_bars must be >= 1, got {self.num_bars}"
            )
        for name in ("max_angle", "duration"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InvalidArgumentError(f"{name} must be positive, got {v}")
        for name in ("scheduled", "exact"):
            if not isinstance(getattr(self, name), bool):
                raise InvalidArgumentError(
                    f"{name} must be True or False, got "
                    f"{getattr(self, name)!r}")
        n = self.certificate_samples
        if isinstance(n, bool) or not isinstance(n, int) or n < 0:
            raise InvalidArgumentError(
                f"certificate_samples must be an integer >= 0, got {n!r}")
        check_seed(self.seed)
        solvers = solver_names()
        if self.solver not in solvers:
            raise InvalidArgumentError(
                f"solver must be one of {solvers}, got {self.solver!r}")
        self.plant.validate()
        bounds = check_rate_bound_map(self.rate_bounds, name="rate_bounds")
        names = wing_parameter_names(self.num_bars)
        for key in bounds:
            if not self.plant.model_file and key not in names:
                raise InvalidArgumentError(
                    f"rate_bounds: {key!r} is not a parameter of the "
                    f"wing's LPV model (parameters: {names})")
        self.validate_failures(None if self.plant.model_file else
                               self.num_bars)

    def validate_failures(self, nu: int | None, *,
                          names: Mapping[str, str] | None = None) -> None:
        """Raises ValueError for a bad failure specification.

        Parameters
        ----------
        nu : int or None
            The candidate actuators, when known (a model file's once it is
            read).
        names : dict, optional
            How the message names a field (e.g. ``{"failures":
            "--failures"}`` on the command line); default the field names.

        Examples
        --------
        >>> SweepConfig(failures=1, gamma0_failed=0.1).validate()
        ... # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        drake_sparse.common.errors.InvalidArgumentError: gamma0_failed = 0.1...
        """
        shown = {"failures": "failures", "gamma0_failed": "gamma0_failed",
                 "failure_mode": "failure_mode", **(names or {})}
        nk, ng, nm = (shown["failures"], shown["gamma0_failed"],
                      shown["failure_mode"])
        k, g = self.failures, self.gamma0_failed
        if isinstance(k, bool) or not isinstance(k, int) or k < 0:
            raise InvalidArgumentError(
                f"{nk} must be an integer >= 0, got {k!r}")
        if self.failure_mode not in FAILURE_MODES:
            raise InvalidArgumentError(
                f"{nm} must be one of {list(FAILURE_MODES)}, got "
                f"{self.failure_mode!r}")
        if g is not None:
            if isinstance(g, bool) or not isinstance(g, (int, float)) or (
                    not (math.isfinite(g) and g > 0)):
                raise InvalidArgumentError(
                    f"{ng} must be a finite number > 0, got {g!r}")
            if not k:
                raise InvalidArgumentError(f"{ng} needs {nk} >= 1")
            if g < max(self.gamma0):
                raise InvalidArgumentError(
                    f"{ng} = {g:g} must be >= every gamma0 of the grid "
                    f"(the largest is {max(self.gamma0):g}): a failure "
                    "cannot improve on the healthy bound")
        elif k:
            raise InvalidArgumentError(
                f"{nk} = {k} needs {ng} (the bound under failure, one "
                "value >= every gamma0 of the grid)")
        if k and nu is not None and k > nu - 1:
            raise InvalidArgumentError(
                f"{nk} = {k} must be at most {nu - 1}: one less than the "
                f"{nu} candidate actuators (a design needs one working "
                "actuator)")

    def failure_spec(self) -> FailureSpec | None:
        """The sweep's :class:`~drake_sparse.common.spec.FailureSpec`, or
        None (``failures = 0``)."""
        if not self.failures:
            return None
        assert self.gamma0_failed is not None  # (validate)
        return FailureSpec(k=self.failures,
                           gamma0_failed=float(self.gamma0_failed),
                           mode=self.failure_mode)


def parse_values(text: str, name: str) -> list[float]:
    """A list of positive numbers from ``a,b,c`` or ``start:stop:count``.

    Parameters
    ----------
    text : str
        E.g. ``"0.07,0.1,0.15"`` or ``"0.07:0.5:12"`` (12 values from 0.07
        to 0.5, evenly spaced, both ends included).
    name : str
        The argument's name, for the error message.

    Returns
    -------
    list of float

    Raises
    ------
    ValueError
        Naming ``name``; also for more than :data:`MAX_SWEEP_POINTS`
        values (checked before they are made).

    Examples
    --------
    >>> parse_values("0.1:0.3:3", "--gamma0")
    [0.1, 0.2, 0.3]
    """
    text = str(text).strip()
    try:
        if ":" in text:
            parts = text.split(":")
            if len(parts) != 3:
                raise ValueError
            a, b, n = float(parts[0]), float(parts[1]), int(parts[2])
            if n < 1 or (n == 1 and a != b) or not a <= b:
                raise ValueError
            # Before linspace: a typo of a count would exhaust memory.
            _check_count(n, name)
            values = [float(round(x, 12)) for x in np.linspace(a, b, n)]
        else:
            items = text.split(",")
            _check_count(len(items), name)
            values = [float(x) for x in items]
    except InvalidArgumentError:
        raise  # too many values: already says so
    except ValueError:
        raise InvalidArgumentError(
            f"{name} must be a comma list (0.1,0.2) or start:stop:count "
            f"(0.07:0.5:12, start <= stop, count >= 1), got {text!r}"
        ) from None
    if not values or any(not (math.isfinite(v) and v > 0) for v in values):
        raise InvalidArgumentError(
            f"{name} values must be positive, got {text!r}"
        )
    if len(set(values)) < len(values):
        raise InvalidArgumentError(f"{name} has repeated values: {text!r}")
    return values


def _check_count(n, name):
    if n > MAX_SWEEP_POINTS:
        raise InvalidArgumentError(
            f"{name} asks for {n:,} values, more than the "
            f"{MAX_SWEEP_POINTS:,} a sweep runs")


def _label(x):
    return f"{x:g}".replace(".", "p")


def group_key(model: str, norm: str, sqrt_ub: float) -> str:
    """The key of one exact search (``lti_hinf_ub14``)."""
    return f"{model}_{norm}_ub{_label(sqrt_ub)}"


def point_key(model: str, norm: str, sqrt_ub: float, gamma0: float) -> str:
    """The key of one point (``lti_hinf_ub14_g0p15``)."""
    return f"{group_key(model, norm, sqrt_ub)}_g{_label(gamma0)}"


def settings_fingerprint(
    config: SweepConfig, plant: str | None = None
) -> dict[str, Any]:
    """The settings that change a point's result (not the grid).

    ``plant``: the fingerprint of a plant of your own
    (:func:`drake_sparse.workflows.plant.model_fingerprint`), None for the
    wing, whose fingerprint is that of the sweeps written before plants
    were configurable (so that they resume).
    """
    d = dataclasses.asdict(config)
    for k in ("models", "norms", "gamma0", "sqrt_gamma_ub", "plant"):
        d.pop(k)
    if not config.failures:
        # A nominal sweep's fingerprint is that of the sweeps written
        # before failures were configurable (so that they resume).
        for k in ("failures", "gamma0_failed", "failure_mode"):
            d.pop(k)
    if plant is not None:
        # The wing's fields do not apply.
        for k in ("num_bars", "max_angle"):
            d.pop(k)
        d["plant"] = plant
    return d
