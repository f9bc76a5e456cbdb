"""The study's scenario: :class:`StudyConfig`, loaded and checked.

The scenario is a commented dataclass in Drake's ``*Config`` style, loaded
from YAML (``models/study.yaml``) with ``yaml_load_typed`` and overridden
field by field (``--set KEY=VALUE``); every field is checked before any
work (:meth:`StudyConfig.validate`). :mod:`drake_sparse.workflows.study`
runs it; :mod:`drake_sparse.workflows.study_tasks` runs its designs and
simulations as executor tasks.
"""

import dataclasses
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from pydrake.common.yaml import yaml_load_typed

from drake_sparse.common.errors import InvalidArgumentError

# One JSON encoding for the whole package (non-finite floats as strings).
from drake_sparse.common.spec import (
    FAILURE_MODES,
    NORMS,
    DesignSpec,
    check_rate_bound_map,
    validate_duration,
)
from drake_sparse.common.untrusted import read_input_text
from drake_sparse.systems.disturbance import DisturbanceConfig
from drake_sparse.wing.lpv import OutputWeights, wing_parameter_names
from drake_sparse.wing.plant import WingParams
from drake_sparse.wing.scenario import wing_disturbance
from drake_sparse.workflows.sweep_config import (
    PlantConfig,
    check_seed,
    solver_names,
)

__all__ = [
    "MIN_DURATION",
    "ResilienceConfig",
    "ReweightingConfig",
    "StudyConfig",
    "check_config_rate_bounds",
    "load_study_config",
    "ub_label",
]

_MODELS = ("lti", "lpv")
# Shortest simulated run [s]: 50 samples of the 0.02 s log and 10 periods
# of the disturbance's held noise (0.1 s), so every metric has data.
MIN_DURATION = 1.0


def ub_label(sqrt_ub: float) -> str:
    """The label of a limit sqrt(gamma_UB) in run and file names
    (``14`` -> ``"14"``, ``8.5`` -> ``"8p5"``)."""
    return f"{sqrt_ub:g}".replace(".", "p")


@dataclass
class ReweightingConfig:
    """Settings of the iterative reweighted l1 loop (paper Sec. III-C).

    The defaults are :class:`~drake_sparse.common.spec.DesignSpec`'s.
    """

    # eps in alpha_i <- 1 / (eps + gamma_i) (Candes, Wakin, Boyd 2008).
    eps: float = DesignSpec.eps
    # Iteration cap of the reweighting loop (a safety net: the loop stops
    # by its own criteria, converged or settled, well before it).
    max_iterations: int = DesignSpec.max_iterations
    # Convergence: relative change of Gamma below this (and the active set
    # unchanged) stops the loop.
    tol: float = DesignSpec.tol
    # Actuators with gamma_i below this are pruned (the paper's 1e-3).
    prune_threshold: float = DesignSpec.prune_threshold


@dataclass
class ResilienceConfig:
    """What tolerating actuator failures costs, and a failure injected
    (issue 19, docs/failures.md).

    The defaults add one run to the study (the failure-injected run of its
    minimal design) and no design: the tolerant designs take from seconds
    (LTI model) to minutes of CPU each (the LPV model's reconfiguring
    bank), so they are asked for with ``modes``.
    """

    # Fault-tolerant designs of every run of the study, one per mode:
    # "passive" (one controller meets gamma0_failed under every failure)
    # and/or "reconfigure" (a bank, one controller per failure scenario);
    # the summary's "price of resilience" compares them with the nominal
    # ones. Empty (the default): none.
    modes: list[str] = field(default_factory=list)
    # Failures tolerated at once by those designs (k).
    failures: int = 1
    # Their bound under failure, gamma0_failed = this x gamma0 (>= 1; the
    # fragility table's 2).
    gamma0_failed_factor: float = 2.0
    # The failure-injected runs: the study's minimal design (fewest
    # actuators; the LPV model's where both tie) and its tolerant
    # versions, with the actuator whose failure is worst for the minimal
    # design failing at failure_time [s] (0, or not before the end of the
    # runs, duration: no such runs).
    failure_time: float = 20.0
    # Seconds between the failure and the controller bank learning it.
    detection_delay: float = 0.1
    # A failure-injected run stops when some |q_j| exceeds this [rad]
    # (three times the LPV box's 0.5: a loop the failure destabilised,
    # whose growing angles would only make the integrator's steps ever
    # smaller); the summary says when.
    stop_angle: float = 1.5

    def validate(self) -> None:
        """Raises ValueError naming the first field out of range."""
        bad = [m for m in self.modes if m not in FAILURE_MODES]
        if bad or len(set(self.modes)) < len(self.modes):
            raise InvalidArgumentError(
                "resilience.modes must be distinct values among "
                f"{list(FAILURE_MODES)}, got {self.modes}")
        k = self.failures
        if isinstance(k, bool) or not isinstance(k, int) or k < 1:
            raise InvalidArgumentError(
                f"resilience.failures must be an integer >= 1, got {k!r}")
        f = self.gamma0_failed_factor
        if not (math.isfinite(f) and f >= 1):
            raise InvalidArgumentError(
                "resilience.gamma0_failed_factor must be >= 1 (a failure "
                f"cannot improve on the healthy bound), got {f}")
        if not (math.isfinite(self.stop_angle) and self.stop_angle > 0):
            raise InvalidArgumentError(
                "resilience.stop_angle must be finite and > 0, got "
                f"{self.stop_angle}")
        for name in ("failure_time", "detection_delay"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise InvalidArgumentError(
                    f"resilience.{name} must be finite and >= 0, got {v}")


@dataclass
class StudyConfig:
    """The paper's study, every field overridable.

    Defaults reproduce the paper's Results section with the modelling
    choices documented in docs/formulations.md.
    """

    # The physical wing (the paper's Table I).
    wing: WingParams = field(default_factory=WingParams)
    # What the regulated output z penalises (docs/formulations.md).
    weights: OutputWeights = field(default_factory=OutputWeights)
    # Largest joint angle of the LPV parameter box [rad]:
    # rho_j = q_j^2 in [0, max_angle^2].
    max_angle: float = 0.5
    # Performance bound gamma0 on w -> z (the paper's 0.15), for both norms.
    gamma0: float = 0.15
    # Actuator limits sqrt(gamma_UB) on ||w -> u_i||_H2 (the paper's 14, 8).
    sqrt_gamma_ub: list[float] = field(default_factory=lambda: [14.0, 8.0])
    # Norms to design for: "hinf" (Theorem 1) and/or "h2" (Theorem 2).
    norms: list[str] = field(default_factory=lambda: ["hinf", "h2"])
    # Design models: "lti" (k2 = 0, one vertex) and/or "lpv" (rho_j = q_j^2).
    models: list[str] = field(default_factory=lambda: ["lti", "lpv"])
    # True: W(rho) affine in rho, K(rho) = W(rho) X^-1 (gain scheduled).
    # False: one constant W (robust) for the LPV model.
    scheduled: bool = True
    # The reweighted l1 loop.
    reweighting: ReweightingConfig = field(default_factory=ReweightingConfig)
    # SDP solver by name (clarabel, scs, csdp, mosek, ...); "default": the
    # project's default (drake_sparse.sparsity.subset_search.default_solver).
    solver: str = "default"
    # Frozen-rho samples per certificate (besides the box vertices).
    certificate_samples: int = 64
    # Disturbance and initial condition of the nonlinear simulations
    # (the wing's: the paper's, drake_sparse.wing.scenario).
    disturbance: DisturbanceConfig = field(default_factory=wing_disturbance)
    # Simulated time of every run [s].
    duration: float = 60.0
    # Noise seed, the same for every run.
    seed: int = 0
    # Write a self-contained Meshcat HTML replay of every run.
    replays: bool = True
    # The plant: empty (default) for the wing above; a model file for a
    # plant of your own (designs and summary only: no nonlinear plant to
    # simulate, so the wing, weights, max_angle, models, disturbance,
    # duration and replays fields do not apply).
    plant: PlantConfig = field(default_factory=PlantConfig)
    # Rate bounds |d rho_j/dt| <= nu_j [1/s] of the LPV designs by
    # parameter name (the wing's "rho_j = q_j^2"; a model file's own
    # names): a parameter-dependent X(rho) (DesignSpec.rate_bounds,
    # docs/lpv.md); the wing's nu_j = 2 max_angle v for |dq_j/dt| <= v.
    # Empty (default): one constant X.
    rate_bounds: dict[str, float] = field(default_factory=dict)
    # Designs that tolerate actuator failures (the price of resilience)
    # and the failure-injected runs (issue 19; the wing only).
    resilience: ResilienceConfig = field(default_factory=ResilienceConfig)

    def validate(self) -> None:
        """Raises ValueError naming the first field that is out of range."""
        self.wing.validate()
        self.weights.validate()
        self.disturbance.validate()
        for name in ("max_angle", "gamma0"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InvalidArgumentError(
                    f"{name} must be finite and > 0, got {v}"
                )
        # At least MIN_DURATION: 50 log samples, 10 noise periods.
        validate_duration(self.duration, minimum=MIN_DURATION)
        if not self.sqrt_gamma_ub or any(
            not (math.isfinite(g) and g > 0) for g in self.sqrt_gamma_ub
        ):
            raise InvalidArgumentError(
                "sqrt_gamma_ub must be a non-empty list of positive numbers, "
                f"got {self.sqrt_gamma_ub}"
            )
        bad = [n for n in self.norms if n not in NORMS]
        if not self.norms or bad:
            raise InvalidArgumentError(
                f"norms must be a non-empty subset of {list(NORMS)}, got "
                f"{self.norms}"
            )
        bad = [m for m in self.models if m not in _MODELS]
        if not self.models or bad:
            raise InvalidArgumentError(
                f"models must be a non-empty subset of {list(_MODELS)}, got "
                f"{self.models}"
            )
        # A repeated entry would run the same designs twice and duplicate
        # summary rows and file names.
        for name in ("sqrt_gamma_ub", "norms", "models"):
            values = getattr(self, name)
            labels = (
                [ub_label(v) for v in values]
                if name == "sqrt_gamma_ub"
                else values
            )
            if len(set(labels)) != len(labels):
                raise InvalidArgumentError(
                    f"{name} lists an entry twice, got {values}"
                )
        if self.certificate_samples < 0:
            raise InvalidArgumentError(
                "certificate_samples must be >= 0, got "
                f"{self.certificate_samples}"
            )
        # The fields the designs and simulations use late, checked here so
        # that a bad one fails before any work.
        check_seed(self.seed)
        solvers = solver_names()
        if self.solver not in solvers:
            raise InvalidArgumentError(
                f"solver must be one of {solvers}, got {self.solver!r}"
            )
        _check_reweighting(self.reweighting)
        self.plant.validate()
        check_config_rate_bounds(self.rate_bounds, self.plant.model_file,
                                 self.wing.num_bars)

        self.resilience.validate()
        if self.resilience.failures > self.wing.num_bars - 1:
            raise InvalidArgumentError(
                f"resilience.failures = {self.resilience.failures} must be "
                f"at most {self.wing.num_bars - 1}: one less than the "
                f"{self.wing.num_bars} candidate actuators")


def check_config_rate_bounds(rate_bounds: Any, model_file: str,
                             num_bars: int) -> None:
    """A config's ``rate_bounds``: numbers >= 0 by parameter name, the
    wing's names when there is no model file (a model file's are checked
    against the file at the first design).

    Raises
    ------
    InvalidArgumentError
        In one line naming ``rate_bounds`` and the entry.
    """
    bounds = check_rate_bound_map(rate_bounds, name="rate_bounds")
    names = wing_parameter_names(num_bars)
    for key in bounds:
        if not model_file and key not in names:
            raise InvalidArgumentError(
                f"rate_bounds: {key!r} is not a parameter of the wing's "
                f"LPV model (parameters: {names})")


# Drake's RandomGenerator takes a 32-bit seed.
def _check_reweighting(rw):
    # The reweighting loop's own checks (what design_sparse_actuators
    # would raise at the first design), under the config's field names.
    from drake_sparse.sparsity.reweighting import check_int, check_number

    check_number("reweighting.eps", rw.eps)
    check_int("reweighting.max_iterations", rw.max_iterations, 1)
    check_number("reweighting.tol", rw.tol)
    check_number("reweighting.prune_threshold", rw.prune_threshold,
                  strict=False)


# A scenario is a few hundred bytes; 1 MB is far above any real one.
_MAX_CONFIG_BYTES = 2**20


def _read_config_text(path):
    """The text of a scenario file, or a one-line ValueError naming it
    (missing, a folder, a FIFO or device, too large, not UTF-8)."""
    name = os.fspath(path)
    if os.path.isdir(name):
        # (The wording of the earlier versions.)
        raise InvalidArgumentError(
            f"config file {name!r}: is a folder, not a file"
        )
    try:
        return read_input_text(
            name, what="config file", limit=_MAX_CONFIG_BYTES
        )
    except FileNotFoundError:
        raise InvalidArgumentError(
            f"config file {name!r}: does not exist"
        ) from None
    except ValueError as e:
        # (The file name quoted, as in the other messages of a config.)
        why = str(e).removeprefix(f"config file {name}: ")
        raise InvalidArgumentError(f"config file {name!r}: {why}") from None
    except OSError as e:
        raise InvalidArgumentError(
            f"config file {name!r}: {e.strerror}"
        ) from None


def _field_types(schema, parts, item):
    """The dataclass field at the dotted path ``parts`` of ``schema``, or
    a ValueError naming ``--set`` and the allowed names."""
    for i, part in enumerate(parts):
        names = {f.name: f for f in dataclasses.fields(schema)}
        if part not in names:
            where = ".".join(parts[:i]) or "the scenario"
            raise InvalidArgumentError(
                f"--set {item!r}: {'.'.join(parts[:i + 1])!r} is not a "
                f"field of {where} (fields: {', '.join(names)})"
            )
        schema = names[part].type
        if i < len(parts) - 1 and not dataclasses.is_dataclass(schema):
            raise InvalidArgumentError(
                f"--set {item!r}: {'.'.join(parts[:i + 1])!r} has no fields"
            )
    if dataclasses.is_dataclass(schema):
        raise InvalidArgumentError(
            f"--set {item!r}: {'.'.join(parts)!r} is a group of fields; set "
            "one of them (e.g. --set "
            f"{'.'.join(parts)}.{dataclasses.fields(schema)[0].name}=...)"
        )


def _override_yaml(item):
    """The YAML document of one ``--set KEY=VALUE``: exactly one key.

    KEY is a dotted field path of :class:`StudyConfig`, VALUE one YAML
    scalar or flow sequence of scalars. The document is built from the key
    in block style, with VALUE on its one line, and parsed back: it must
    hold that one key with VALUE's own value, so a VALUE such as ``20,
    norms: [h2]`` cannot add keys (it is refused).
    """
    import yaml

    key, sep, value = item.partition("=")
    key, value = key.strip(), value.strip()
    if not sep or not key:
        raise InvalidArgumentError(
            f"--set {item!r} must look like key=value, e.g. duration=10"
        )
    parts = key.split(".")
    if any(not p.isidentifier() for p in parts):
        raise InvalidArgumentError(
            f"--set {item!r}: KEY must be a dotted field name such as "
            f"wing.num_bars, got {key!r}"
        )
    _field_types(StudyConfig, parts, item)
    if not value or "\n" in value or "\r" in value:
        raise InvalidArgumentError(
            f"--set {item!r}: VALUE must be one YAML scalar or [list] on "
            "one line (e.g. 20, [14, 8], true)"
        )
    bad = (
        f"--set {item!r}: VALUE must be one YAML scalar or a [list] of "
        "scalars (e.g. 20, [14, 8], true), for one key; use one --set per "
        "field"
    )
    try:
        parsed = yaml.safe_load(value)
    except yaml.YAMLError:
        raise InvalidArgumentError(
            f"--set {item!r}: key {key!r}: {value!r} is not a YAML value "
            "(e.g. 20, [14, 8], true)"
        ) from None
    scalar = (str, int, float, bool)
    if not (isinstance(parsed, scalar) or (isinstance(parsed, list) and all(
            isinstance(v, scalar) for v in parsed))):
        raise InvalidArgumentError(bad)
    lines = [f"{'  ' * i}{p}:" for i, p in enumerate(parts)]
    lines[-1] += f" {value}"
    text = "\n".join(lines) + "\n"
    expected = parsed
    for p in reversed(parts):
        expected = {p: expected}
    try:
        ok = yaml.safe_load(text) == expected
    except yaml.YAMLError:
        ok = False
    if not ok:
        raise InvalidArgumentError(bad)
    return text


def _yaml_problem(e):
    """A one-line description of a YAML syntax error."""
    mark = getattr(e, "problem_mark", None)
    where = ""
    if mark is not None:
        where = f" at line {mark.line + 1}, column {mark.column + 1}"
    problem = getattr(e, "problem", None) or str(e)
    return f"invalid YAML{where}: {' '.join(str(problem).split())}"


def load_study_config(
    path: str | os.PathLike[str] | None = None, *, overrides: Sequence[str] = ()
) -> StudyConfig:
    """Loads a study scenario, then applies ``key=value`` overrides.

    Parameters
    ----------
    path : str or os.PathLike, optional
        A YAML file in the :class:`StudyConfig` schema; None starts from the
        defaults.
    overrides : sequence of str
        Each ``dotted.key=value``: one field (a dotted path of the
        schema) and one YAML scalar or flow sequence, e.g.
        ``duration=10``, ``sqrt_gamma_ub=[14]``, ``wing.k2=0``; a value
        that would set other keys is refused.

    An empty file, or one of comments only, is the defaults.

    Returns
    -------
    StudyConfig

    Raises
    ------
    ValueError
        One line naming the file (missing, a folder, a FIFO or device,
        larger than 1 MB, not UTF-8, invalid YAML, a value that does not
        fit the schema) or ``--set`` and its key; or the first field out
        of range (:meth:`StudyConfig.validate`, every field, including the
        solver, the seed and the reweighting settings).

    Examples
    --------
    >>> load_study_config(overrides=["duration=abc"])  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    drake_sparse.common.errors.InvalidArgumentError: --set 'duration=abc':...
    """
    import yaml

    config = StudyConfig()
    if path is not None:
        text = _read_config_text(path)
        try:
            # yaml_load_typed fails on a document with no node at all.
            empty = yaml.safe_load(text) is None
        except yaml.YAMLError as e:
            raise InvalidArgumentError(
                f"config file {os.fspath(path)!r}: {_yaml_problem(e)}"
            ) from None
        try:
            if not empty:
                config = yaml_load_typed(
                    schema=StudyConfig, data=text, defaults=config
                )
        except yaml.YAMLError as e:
            raise InvalidArgumentError(
                f"config file {os.fspath(path)!r}: {_yaml_problem(e)}"
            ) from None
        except (RuntimeError, ValueError, TypeError) as e:
            raise InvalidArgumentError(
                f"config file {os.fspath(path)!r}: {' '.join(str(e).split())}"
            ) from None
    for item in overrides:
        data = _override_yaml(item)
        key = item.partition("=")[0].strip()
        try:
            config = yaml_load_typed(
                schema=StudyConfig, data=data, defaults=config
            )
        except yaml.YAMLError:
            raise InvalidArgumentError(
                f"--set {item!r}: key {key!r}: not a YAML value (e.g. 20, "
                "[14, 8], true)"
            ) from None
        except (RuntimeError, ValueError, TypeError) as e:
            raise InvalidArgumentError(
                f"--set {item!r}: key {key!r}: {' '.join(str(e).split())}"
            ) from None
    config.validate()
    return config
