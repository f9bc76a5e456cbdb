"""Reading and writing the design file (format:
:mod:`drake_sparse.design.sparse_design`).

:func:`write_design_file` writes one strict-JSON object atomically,
:func:`read_design_file` reads it back refusing anything that is not UTF-8
strict JSON, and :func:`design_kwargs` checks every key's type and shape
and returns the arguments of
:class:`~drake_sparse.design.sparse_design.SparseDesign`.
The checks of the numbers against each other and against the certificate
are in :mod:`drake_sparse.design.checks`.
"""

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from drake_sparse.certify.certificate import Certificate
from drake_sparse.common.codec import decode
from drake_sparse.common.errors import DesignFileError
from drake_sparse.common.files import atomic_write
from drake_sparse.common.spec import NORMS, FailureSpec
from drake_sparse.common.untrusted import (
    parse_json,
    read_input_text,
    show_value,
)
from drake_sparse.design.bank import bank_from_json
from drake_sparse.design.checks import as_array
from drake_sparse.design.history import ReweightIteration
from drake_sparse.model.lpv import AffineLpvModel

__all__ = [
    "DESIGN_FORMAT",
    "DESIGN_VERSION",
    "design_kwargs",
    "read_design_file",
    "write_design_file",
]

#: Value of the ``format`` key of a design file.
DESIGN_FORMAT = "drake_sparse.SparseDesign"
#: Value of the ``version`` key of a design file.
DESIGN_VERSION = 1


def _check_actuators(act, nu):
    """The active set as the format states it: distinct indices in
    ``[0, nu)``, sorted."""
    for i in act:
        if not 0 <= i < nu:
            raise DesignFileError(
                f"key 'actuators': index {i} is not in 0..{nu - 1} (the "
                f"model has {nu} actuators)"
            )
    if len(set(act)) != len(act):
        raise DesignFileError(
            f"key 'actuators': repeated indices in {show_value(act)}"
        )
    if act != sorted(act):
        raise DesignFileError(
            f"key 'actuators': not sorted: {show_value(act)} (the format "
            "stores the active set sorted)"
        )


def design_kwargs(d: object) -> dict[str, Any]:
    """The keyword arguments of ``SparseDesign`` from a design dict.

    Checks the keys, their types and the shapes of the matrices (see
    :meth:`SparseDesign.from_dict`), not how the numbers fit together.

    Parameters
    ----------
    d : dict
        A design as written by :meth:`SparseDesign.to_dict`.

    Returns
    -------
    dict
        ``norm``, ``gamma0``, ..., ``multipliers``: the dataclass's fields.

    Raises
    ------
    DesignFileError
        Naming the missing or malformed key.
    """
    if not isinstance(d, dict):
        raise DesignFileError(
            f"a design must be a JSON object, got {type(d).__name__}"
        )
    required = ("format", "version", "norm", "gamma0", "gamma_ub",
                "scheduled", "actuators", "gammas", "X", "W", "Z",
                "gain_coefficients", "model")
    missing = [k for k in required if k not in d]
    if missing:
        raise DesignFileError(f"missing keys {missing}")
    if d["format"] != DESIGN_FORMAT:
        raise DesignFileError(
            f"key 'format': expected {DESIGN_FORMAT!r}, got "
            f"{show_value(d['format'])}"
        )
    if d["version"] != DESIGN_VERSION or isinstance(d["version"], bool):
        raise DesignFileError(
            f"key 'version': this reader understands version "
            f"{DESIGN_VERSION}, got {show_value(d['version'])}"
        )
    if d["norm"] not in NORMS:
        raise DesignFileError(
            f"key 'norm': must be one of {NORMS}, got {show_value(d['norm'])}"
        )
    for key in ("gamma0", "gamma_ub"):
        v = decode(d[key])
        finite = key == "gamma0"
        if isinstance(v, bool) or not isinstance(v, int | float) or not (
            v > 0 and (math.isfinite(v) or not finite)
        ):
            what = "finite number" if finite else 'number or "inf"'
            raise DesignFileError(
                f"key {key!r}: must be a positive {what}, got "
                f"{show_value(d[key])}"
            )
    if not isinstance(d["scheduled"], bool):
        raise DesignFileError(
            f"key 'scheduled': must be true or false, got "
            f"{d['scheduled']!r}"
        )
    act = d["actuators"]
    if not isinstance(act, list) or not all(
        isinstance(i, int) and not isinstance(i, bool) for i in act
    ):
        raise DesignFileError(
            "key 'actuators': must be a list of 0-based ints, got "
            f"{show_value(act)}"
        )
    if not isinstance(d["model"], dict):
        raise DesignFileError("key 'model': must be an object")
    try:
        model = AffineLpvModel.from_dict(d["model"])
    except KeyError as e:
        raise DesignFileError(f"key 'model': missing key {e}") from None
    except (TypeError, ValueError, OverflowError) as e:
        raise DesignFileError(f"key 'model': {e}") from None
    nx, nu, nz = model.nx, model.nu, model.nz
    # Before anything indexes with them (W's rows, gammas).
    _check_actuators(act, nu)
    X = as_array("X", d["X"], (nx, nx))
    W = as_array("W", d["W"], ndim=3)
    gammas = as_array("gammas", d["gammas"], (nu,))
    Z = None if d["Z"] is None else as_array("Z", d["Z"], (nz, nz))
    for i in range(nu):
        if i not in act and W.ndim == 3 and W.shape[1] == nu and np.any(
            W[:, i, :]
        ):
            raise DesignFileError(
                f"key 'W': actuator {i} is pruned (not in 'actuators') "
                "but its rows of W are not exactly zero"
            )
    history = d.get("history", [])
    if not isinstance(history, list):
        raise DesignFileError("key 'history': must be a list")
    try:
        history = [ReweightIteration.from_dict(h) for h in history]
    except DesignFileError as e:
        raise DesignFileError(f"key 'history': {e}") from None
    except OverflowError as e:
        # int("inf") of an iteration number (from_dict catches the rest).
        raise DesignFileError(f"key 'history': malformed entry ({e})") \
            from None
    stats = d.get("solver_stats", {})
    if not isinstance(stats, dict):
        raise DesignFileError("key 'solver_stats': must be an object")
    cert = d.get("certificate")
    if cert is not None:
        try:
            cert = Certificate.from_dict(cert)
        except (TypeError, ValueError, OverflowError) as e:
            raise DesignFileError(f"key 'certificate': {e}") from None
    formulation = d.get("formulation", "vertices")
    if formulation not in ("vertices", "multiplier", "cuts"):
        raise DesignFileError(
            "key 'formulation': must be 'vertices', 'multiplier' or 'cuts', "
            "got "
            f"{show_value(formulation)}"
        )
    multipliers = decode(d.get("multipliers"))
    if multipliers is not None and not isinstance(multipliers, dict):
        raise DesignFileError("key 'multipliers': must be an object or null")
    failures = d.get("failures")
    if failures is not None:
        try:
            failures = FailureSpec.from_dict(failures)
        except ValueError as e:
            raise DesignFileError(f"key 'failures': {e}") from None
    bank = bank_from_json(d.get("bank"), nx=nx, nu=nu, nz=nz,
                          w_shape=W.shape)
    scenario_lyapunov = bank_from_json(
        d.get("scenario_lyapunov"), nx=nx, nu=nu, nz=nz, w_shape=W.shape,
        key="scenario_lyapunov")
    failure_cert = decode(d.get("failure_certificate"))
    if failure_cert is not None and not isinstance(failure_cert, dict):
        raise DesignFileError(
            "key 'failure_certificate': must be an object or null")
    passive_Z = d.get("scenario_Z")
    if passive_Z is not None:
        if not isinstance(passive_Z, list) or not all(
                isinstance(e, dict) and "Z" in e for e in passive_Z):
            raise DesignFileError(
                "key 'scenario_Z': must be a list of objects with 'Z'")
        passive_Z = [as_array(f"scenario_Z[{j}].Z", e["Z"], (nz, nz))
                     for j, e in enumerate(passive_Z)]
    X_coeffs = rate_bounds = pdlf = None
    if d.get("X_coeffs") is not None:
        p = model.num_params
        X_coeffs = as_array("X_coeffs", d["X_coeffs"], (1 + p, nx, nx))
        rb = d.get("rate_bounds")
        if not isinstance(rb, list) or len(rb) != p:
            raise DesignFileError(
                f"key 'rate_bounds': must be a list of p = {p} numbers >= 0 "
                '(or "inf") with X_coeffs')
        rb = [decode(v) for v in rb]
        if any(isinstance(v, bool) or not isinstance(v, int | float)
               or not v >= 0 for v in rb):
            raise DesignFileError(
                f"key 'rate_bounds': {show_value(rb)}, expected numbers >= 0"
                ' or "inf"')
        rate_bounds = np.array(rb, dtype=float)
        pdlf = decode(d.get("pdlf"))
        if pdlf is not None and not isinstance(pdlf, dict):
            raise DesignFileError("key 'pdlf': must be an object or null")
        if d["gain_coefficients"] is not None:
            raise DesignFileError(
                "key 'gain_coefficients': must be null with X_coeffs (the "
                "gain W(rho) X(rho)^-1 is not affine in rho)")
    elif d.get("rate_bounds") is not None or d.get("pdlf") is not None:
        raise DesignFileError("key 'rate_bounds': needs 'X_coeffs'")
    return dict(
        norm=d["norm"],
        gamma0=decode(d["gamma0"]),
        gamma_ub=decode(d["gamma_ub"]),
        actuators=act,
        gammas=gammas,
        X=X,
        W=W,
        Z=Z,
        model=model,
        scheduled=d["scheduled"],
        history=history,
        solver_stats=decode(stats),
        certificate=cert,
        formulation=formulation,
        multipliers=multipliers,
        failures=failures,
        bank=bank,
        passive_Z=passive_Z,
        failure_certificate=failure_cert,
        scenario_lyapunov=scenario_lyapunov,
        X_coeffs=X_coeffs,
        rate_bounds=rate_bounds,
        pdlf=pdlf,
    )


def write_design_file(path: str | os.PathLike[str],
                      d: Mapping[str, Any]) -> Path:
    """Writes the JSON object ``d`` to ``path`` atomically.

    The JSON is written to a temporary file in the same folder and moved
    over ``path`` with ``os.replace``, so ``path`` never holds a
    half-written file; ``d`` is serialised first, so one that cannot be
    never touches the file.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write (parent folder must exist).
    d : dict
        JSON-ready (strict: no NaN or Infinity).

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    path = Path(path)
    text = json.dumps(d, indent=1, allow_nan=False)
    with atomic_write(path) as f:
        f.write(text)
        f.write("\n")
    return path


def read_design_file(path: str | os.PathLike[str]) -> Any:
    """The JSON object in ``path``, refusing what is not strict JSON.

    Parameters
    ----------
    path : str or os.PathLike
        The design file.

    Returns
    -------
    object
        The parsed JSON (a dict for a design file).

    Raises
    ------
    DesignFileError
        For a directory, FIFO, device or file larger than
        :data:`~drake_sparse.common.untrusted.MAX_INPUT_BYTES`, a file that is
        not
        UTF-8 text or not strict JSON (NaN, integers of more than 18
        digits, nesting too deep); one line naming the file.
    FileNotFoundError
        When ``path`` does not exist.
    """
    path = Path(path)
    if path.is_dir():
        raise DesignFileError(f"design file {path}: is a directory")
    # Bounded, regular files only (a FIFO would block, /dev/zero never
    # ends); strict JSON without huge integers or deep nesting, which
    # would otherwise surface as OverflowError or RecursionError later.
    try:
        text = read_input_text(path, what="design file")
        return parse_json(text, source=f"design file {path}")
    except FileNotFoundError:
        raise
    except ValueError as e:
        raise DesignFileError(str(e)) from None
