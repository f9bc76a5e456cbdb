"""Argument checks and formatting of :mod:`drake_sparse.reweighting`
(split out of it to keep it short)."""

import math

import numpy as np

from drake_sparse.lpv import AffineLpvModel
from drake_sparse.spec import validate_norm


def _check_common(model, norm, gamma0, gamma_ub, scheduled):
    if not isinstance(model, AffineLpvModel):
        raise ValueError(
            f"model must be an AffineLpvModel, got {type(model).__name__}"
        )
    validate_norm(norm)
    try:
        gamma0 = float(gamma0)
        gamma_ub = float(gamma_ub)
    except (TypeError, ValueError):
        raise ValueError(
            f"gamma0 and gamma_ub must be numbers, got {gamma0!r}, "
            f"{gamma_ub!r}"
        ) from None
    if not (math.isfinite(gamma0) and gamma0 > 0):
        raise ValueError(f"gamma0 must be positive and finite, got {gamma0}")
    if not gamma_ub > 0:
        raise ValueError(f"gamma_ub must be positive, got {gamma_ub}")
    if not isinstance(scheduled, bool | np.bool_):
        raise ValueError(f"scheduled must be True or False, got {scheduled!r}")
    return gamma0, gamma_ub, bool(scheduled)


def _check_number(name, value, *, minimum=0.0, strict=True):
    ok = isinstance(value, int | float | np.floating | np.integer) and (
        not isinstance(value, bool)) and math.isfinite(value) and (
        value > minimum if strict else value >= minimum)
    if not ok:
        rel = ">" if strict else ">="
        raise ValueError(
            f"{name} must be finite and {rel} {minimum:g}, got {value!r}"
        )


def _check_int(name, value, minimum):
    if isinstance(value, bool) or not isinstance(
        value, int | np.integer
    ) or value < minimum:
        raise ValueError(
            f"{name} must be an integer >= {minimum}, got {value!r}"
        )


def _fmt_vec(v):
    return "[" + ", ".join(f"{x:.3g}" for x in v) + "]"
