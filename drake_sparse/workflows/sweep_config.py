"""A sweep's grid and settings, and the keys of its points.

:class:`SweepConfig` is what ``drake-sparse sweep`` runs
(:func:`drake_sparse.workflows.sweep.run_sweep`); :func:`parse_values` reads its
lists of numbers from the command line. The keys name a point (and its
design file) and a group (one exact search) in ``sweep.json``; the
fingerprint is what an earlier output must match to be resumed.
"""

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from drake_sparse.common.spec import NORMS

__all__ = ["SweepConfig", "parse_values"]

MODELS = ("lti", "lpv")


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

    def validate(self):
        """Raises ValueError naming the first field out of range."""
        for name, allowed in (("models", MODELS), ("norms", NORMS)):
            v = getattr(self, name)
            if not v or any(x not in allowed for x in v) or len(set(v)) < len(
                    v):
                raise ValueError(
                    f"{name} must be distinct values among {list(allowed)}, "
                    f"got {v}")
        for name in ("gamma0", "sqrt_gamma_ub"):
            v = getattr(self, name)
            if not v or any(not (math.isfinite(x) and x > 0) for x in v):
                raise ValueError(
                    f"{name} must be positive finite numbers, got {v}")
            if len(set(v)) < len(v):
                raise ValueError(f"{name} has repeated values: {v}")
        if not (isinstance(self.num_bars, int) and self.num_bars >= 1):
            raise ValueError(f"num_bars must be >= 1, got {self.num_bars}")
        for name in ("max_angle", "duration"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be positive, got {v}")


def parse_values(text, name):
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
        Naming ``name``.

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
            values = [float(round(x, 12)) for x in np.linspace(a, b, n)]
        else:
            values = [float(x) for x in text.split(",")]
    except ValueError:
        raise ValueError(
            f"{name} must be a comma list (0.1,0.2) or start:stop:count "
            f"(0.07:0.5:12, start <= stop, count >= 1), got {text!r}"
        ) from None
    if not values or any(not (math.isfinite(v) and v > 0) for v in values):
        raise ValueError(f"{name} values must be positive, got {text!r}")
    if len(set(values)) < len(values):
        raise ValueError(f"{name} has repeated values: {text!r}")
    return values


def _label(x):
    return f"{x:g}".replace(".", "p")


def group_key(model, norm, sqrt_ub):
    return f"{model}_{norm}_ub{_label(sqrt_ub)}"


def point_key(model, norm, sqrt_ub, gamma0):
    return f"{group_key(model, norm, sqrt_ub)}_g{_label(gamma0)}"


def settings_fingerprint(config):
    """The settings that change a point's result (not the grid)."""
    d = dataclasses.asdict(config)
    for k in ("models", "norms", "gamma0", "sqrt_gamma_ub"):
        d.pop(k)
    return d
