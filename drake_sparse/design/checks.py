"""Checks of a design against its file, its certificate and a plant.

What :meth:`drake_sparse.design.sparse_design.SparseDesign.load` verifies beyond
types
and shapes (every invariant that is cheap: no LMI, no norm), the optional
re-run of the certificate, and :func:`check_model_matches`, which tells
whether a plant is the model a design was certified for.
"""

import math

import numpy as np

from drake_sparse.certify.certificate import design_fingerprints
from drake_sparse.certify.certify import DEFAULT_TOLERANCES, certify_design
from drake_sparse.model.lpv import AffineLpvModel

__all__ = [
    "DesignFileError",
    "ModelMismatchError",
    "as_array",
    "check_certificate",
    "check_model_matches",
    "check_numbers",
    "recertify",
]


class DesignFileError(ValueError):
    """A design file or dict that is not a valid :class:`SparseDesign`.

    The message names the bad key (and the file, when loading one).
    """


class ModelMismatchError(ValueError):
    """A plant that is not the model a design was made (and certified) for.

    Raised by :meth:`SparseDesign.check_model`; the message names the first
    matrix and coefficient (or the box bound) that differs.
    """


# The design's numbers checked on load, with the certificate's tolerances:
# a file that was not edited meets them exactly; beyond them it was.
_SYMMETRY_RTOL = DEFAULT_TOLERANCES["symmetry_rtol"]
_GAMMA_UB_RTOL = DEFAULT_TOLERANCES["norm_rtol"]
# Recomputing W_j X^-1 can differ in the last bits across platforms
# (LAPACK); anything beyond 1e-9 of the largest gain means an edit.
_GAIN_RTOL = 1e-9
_MATRIX_NAMES = ("A", "Bu", "Bw", "Cz", "Du", "Dw")


def as_array(key, value, shape=None, ndim=None):
    """A float array from ``value``, with errors naming ``key``."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as e:
        raise DesignFileError(
            f"key {key!r}: must be a (nested) list of numbers ({e})"
        ) from None
    if ndim is not None and arr.ndim != ndim:
        raise DesignFileError(
            f"key {key!r}: must be a {ndim}-D array, got ndim {arr.ndim} "
            f"(shape {arr.shape})"
        )
    if shape is not None and arr.shape != shape:
        raise DesignFileError(
            f"key {key!r}: must have shape {shape}, got {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise DesignFileError(f"key {key!r}: has non-finite entries")
    return arr


def _coefficients(M, p):
    """``(1 + p, rows, cols)``: a constant matrix padded with zero terms."""
    M = np.asarray(M, dtype=float)
    if M.shape[0] == 1 + p:
        return M
    out = np.zeros((1 + p, *M.shape[1:]))
    out[0] = M[0]
    return out


def check_numbers(design, d):
    """The cheap invariants of a loaded design (see ``from_dict``)."""
    X, nu = design.X, design.model.nu
    scale = float(np.max(np.abs(X))) if X.size else 0.0
    asym = float(np.max(np.abs(X - X.T))) if X.size else 0.0
    if asym > _SYMMETRY_RTOL * scale:
        raise DesignFileError(
            f"key 'X': not symmetric (max |X - X^T| = {asym:.3e} > "
            f"{_SYMMETRY_RTOL:g} * max |X| = {scale:.3e})"
        )
    try:
        np.linalg.cholesky(0.5 * (X + X.T))
    except np.linalg.LinAlgError:
        ev = float(np.linalg.eigvalsh(0.5 * (X + X.T))[0])
        raise DesignFileError(
            f"key 'X': not positive definite (min eigenvalue {ev:.3e})"
        ) from None
    g, act = design.gammas, design.actuators
    for i in range(nu):
        if g[i] < 0:
            raise DesignFileError(
                f"key 'gammas': gamma_{i} = {g[i]:.6g} is negative"
            )
        if i in act and not g[i] > 0:
            raise DesignFileError(
                f"key 'gammas': actuator {i} is active but gamma_{i} = "
                f"{g[i]:.6g} is not positive"
            )
        if i not in act and g[i] != 0:
            raise DesignFileError(
                f"key 'gammas': actuator {i} is pruned but gamma_{i} = "
                f"{g[i]:.6g} (must be 0)"
            )
        if g[i] > design.gamma_ub * (1 + _GAMMA_UB_RTOL):
            raise DesignFileError(
                f"key 'gammas': gamma_{i} = {g[i]:.9g} is above gamma_ub = "
                f"{design.gamma_ub:.9g} (tolerance {_GAMMA_UB_RTOL:g} "
                "relative)"
            )
    K = as_array("gain_coefficients", d["gain_coefficients"], design.W.shape)
    for i in design.pruned:
        if np.any(K[:, i, :]):
            raise DesignFileError(
                f"key 'gain_coefficients': actuator {i} is pruned but its "
                "gain rows are not exactly zero"
            )
    ref = design.gain_coefficients()
    scale = max(float(np.max(np.abs(ref))), 1e-300)
    if np.max(np.abs(K - ref)) > _GAIN_RTOL * scale:
        raise DesignFileError(
            "key 'gain_coefficients': does not match W X^-1 (max "
            f"difference {np.max(np.abs(K - ref)):.3e}); the file "
            "is corrupted or was edited"
        )


def check_certificate(design, *, allow_uncertified):
    """The certificate is present, passed and about this design's data."""
    cert = design.certificate
    if cert is None:
        if allow_uncertified:
            return
        raise DesignFileError(
            "key 'certificate': missing (the design was never certified); "
            "re-run the design, or pass allow_uncertified=True to inspect it"
        )
    if not cert.passed and not allow_uncertified:
        first = cert.failures[0] if cert.failures else "no failure recorded"
        raise DesignFileError(
            f"key 'certificate': says passed: false ({first}); pass "
            "allow_uncertified=True to inspect it"
        )
    failed = [c["name"] for c in cert.checks if not c["passed"]]
    if cert.passed and (cert.failures or failed):
        what = cert.failures[0] if cert.failures else f"check {failed[0]!r}"
        raise DesignFileError(
            "key 'certificate': says passed: true but records a failure "
            f"({what}); the file was edited"
        )
    for key, mine, theirs in (
        ("norm", design.norm, cert.norm),
        ("gamma0", design.gamma0, cert.gamma0),
        ("actuators", list(design.actuators), list(cert.actuators)),
    ):
        if mine != theirs:
            raise DesignFileError(
                f"key {key!r}: is {mine!r} but the certificate checked "
                f"{theirs!r}; the file was edited after certification"
            )
    if cert.gamma_ub is not None and cert.gamma_ub != design.gamma_ub:
        raise DesignFileError(
            f"key 'gamma_ub': is {design.gamma_ub!r} but the certificate "
            f"checked {cert.gamma_ub!r}; the file was edited after "
            "certification"
        )
    if not cert.fingerprints:
        return
    now = design_fingerprints(design.model, X=design.X, W=design.W,
                              gammas=design.gammas, Z=design.Z)
    for key in sorted(set(now) | set(cert.fingerprints)):
        if now.get(key) != cert.fingerprints.get(key):
            top, _, sub = key.partition(".")
            what = f"key {top!r}" + (f" ({key})" if sub else "")
            raise DesignFileError(
                f"{what}: differs from the data its certificate checked "
                "(SHA-256 fingerprint mismatch); the file was edited after "
                "certification"
            )


def recertify(design):
    """Runs certify_design on the design's own data; refuses a failure."""
    old = design.certificate
    num_samples = 64
    if old is not None and "num_samples" in old.margins:
        num_samples = int(old.margins["num_samples"])
    ub = design.gamma_ub
    # A multiplier-form design (drake_sparse.lmi.formulations) is re-certified
    # with its stored multipliers, as when it was made.
    extra = {}
    if getattr(design, "multipliers", None) is not None:
        extra["multipliers"] = design.multipliers
    cert = certify_design(
        design.model, norm=design.norm, gamma0=design.gamma0, X=design.X,
        W=design.W, gammas=design.gammas, Z=design.Z,
        actuators=design.actuators, num_samples=num_samples,
        seed=0 if old is None else old.seed,
        gamma_ub=ub if math.isfinite(ub) else None,
        solver_status=None if old is None else old.solver_status, **extra,
    )
    if not cert.passed:
        raise DesignFileError(
            "key 'certificate': re-running the certificate on the file's "
            f"data fails: {cert.failures[0]}"
        )
    return cert


def check_model_matches(design, model, *, rtol=1e-6, atol=1e-9,
                        matrices=_MATRIX_NAMES, box=True):
    """Raises unless ``model`` is ``design.model``, up to rounding.

    Use it before running the design on a plant: the certificate
    covers ``design.model`` (and its box) only. Every coefficient
    ``M_j`` of ``A``, ``Bu``, ``Bw``, ``Cz``, ``Du``, ``Dw`` must
    satisfy ``max |M_j - M_j^design| <= atol + rtol * max
    |M_j^design|`` (a matrix that does not depend on rho has
    ``M_j = 0`` for ``j >= 1``), and the plant's box must lie inside the
    design's, each bound to the same tolerance.

    The defaults accept a model rebuilt from the same parameters (on
    this machine ``wing_lpv_model(WingParams())`` built twice is equal
    bit for bit; another BLAS or route may differ by rounding, orders
    below 1e-6) and refuse physical changes: measured on the 5-bar wing,
    0.1 % more stiffness ``k1`` changes the largest coefficient entry by
    1.0e-3 relative, 0.1 % more length by 2.0e-3, 1 % more mass by 9.9e-3.
    They are not a robustness margin: the design is certified for its
    own model only.

    Parameters
    ----------
    design : SparseDesign
        The design (its ``model`` is the reference).
    model : AffineLpvModel
        The plant the design is about to control, in LPV form.
    rtol, atol : float
        Relative (to the largest entry of each design coefficient) and
        absolute tolerances, >= 0.
    matrices : sequence of str
        Which of ``A``, ``Bu``, ``Bw``, ``Cz``, ``Du``, ``Dw`` to compare
        (default all). ``("A", "Bu", "Bw")`` compares the physical plant
        only, for a caller that rebuilt the model with its own performance
        output (``Cz``, ``Du``, ``Dw`` are design weights, not physics).
    box : bool
        Also require the plant's box inside the design's (default). False
        for a caller whose box is not a property of the plant (the wing's
        box comes from the chosen ``max_angle``; the controller clips rho
        to the design's box anyway).

    Raises
    ------
    ModelMismatchError
        (a ValueError) naming the first dimension, matrix and
        coefficient (0: constant term, j: coefficient of rho_{j-1}), or
        box bound that differs, with both values.
    ValueError
        For a ``model`` that is not an AffineLpvModel or bad tolerances.

    """
    if not isinstance(model, AffineLpvModel):
        raise ValueError(
            f"model must be an AffineLpvModel, got {type(model).__name__}"
        )
    rtol, atol = float(rtol), float(atol)
    if not (rtol >= 0 and atol >= 0):
        raise ValueError(
            f"rtol and atol must be >= 0, got {rtol} and {atol}"
        )
    mine = design.model
    matrices = tuple(matrices)
    unknown = [n for n in matrices if n not in _MATRIX_NAMES]
    if unknown:
        raise ValueError(
            f"matrices must be among {_MATRIX_NAMES}, got {unknown}"
        )
    for dim in ("nx", "nu", "nw", "nz", "num_params"):
        a, b = getattr(model, dim), getattr(mine, dim)
        if a != b:
            raise ModelMismatchError(
                f"the plant has {dim} = {a}, the design's model "
                f"{mine.name or '(unnamed)'} has {dim} = {b}"
            )
    p = mine.num_params
    for name in matrices:
        given = _coefficients(getattr(model, name), p)
        ref = _coefficients(getattr(mine, name), p)
        for j in range(1 + p):
            diff = np.abs(given[j] - ref[j])
            scale = float(np.max(np.abs(ref[j]))) if ref[j].size else 0.0
            allowed = atol + rtol * scale
            if diff.size and float(np.max(diff)) > allowed:
                r, c = np.unravel_index(int(np.argmax(diff)), diff.shape)
                term = "constant term" if j == 0 else f"rho_{j - 1} term"
                raise ModelMismatchError(
                    f"the plant's {name} differs from the design's model "
                    f"in coefficient {j} ({term}) at entry ({r}, {c}): "
                    f"{given[j][r, c]:.9g} vs {ref[j][r, c]:.9g} (max "
                    f"difference {float(np.max(diff)):.3e} > atol "
                    f"{atol:g} + rtol {rtol:g} * {scale:.3e})"
                )
    for j in range(p if box else 0):
        lo, hi = float(model.rho_lower[j]), float(model.rho_upper[j])
        dlo, dhi = float(mine.rho_lower[j]), float(mine.rho_upper[j])
        if lo < dlo - (atol + rtol * abs(dlo)) or hi > dhi + (
            atol + rtol * abs(dhi)
        ):
            raise ModelMismatchError(
                f"the plant's box for rho_{j} is [{lo:.9g}, {hi:.9g}], "
                f"outside the design's [{dlo:.9g}, {dhi:.9g}] (the "
                "certificate covers only the design's box)"
            )
