"""The LPV model file: an :class:`~drake_sparse.model.lpv.AffineLpvModel` on
disk.

A model file is the ``model`` object of a design file
(:mod:`drake_sparse.design.sparse_design`) on its own: one JSON object (or an
NPZ archive
with the same keys) that a user can write by hand for their own plant and
pass to ``drake-sparse design --model-file``.

Keys (JSON)
-----------
``A``, ``Bu``, ``Bw``, ``Cz``, ``Du``, ``Dw`` (required)
    Each either one matrix (a list of rows: the matrix does not depend on
    rho) or a list of ``1 + p`` matrices ``[M0, M1, ..., Mp]`` meaning
    ``M(rho) = M0 + sum_j rho_j M_j``. Shapes: ``A`` is ``nx x nx``, ``Bu``
    ``nx x nu`` (one column per candidate actuator), ``Bw`` ``nx x nw``,
    ``Cz`` ``nz x nx``, ``Du`` ``nz x nu``, ``Dw`` ``nz x nw``.
``rho_lower``, ``rho_upper``
    The parameter box, ``p`` numbers each (omit both, or give ``[]``, for
    an LTI model).
``parameter_names``
    Optional, ``p`` strings.
``name``
    Optional label.
``format``, ``version``
    Optional: ``"drake_sparse.AffineLpvModel"`` and ``1``.

Every number must be finite; nothing else is accepted (a misspelt key is an
error, not ignored). The first problem found is reported in one line with
its key path, e.g. ``key 'Du': shape (5, 2), expected (5, 3) (nz = 5
from 'Cz', nu = 3 from 'Bu')`` or ``key 'Bu'[1][0]: not finite (nan)``
(``[1]``: the coefficient of ``rho_0``, then the row).
"""

import json
import math
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from drake_sparse.model.lpv import AffineLpvModel

__all__ = [
    "MODEL_FORMAT",
    "MODEL_VERSION",
    "ModelFileError",
    "load_lpv_model",
    "lpv_model_from_dict",
    "save_lpv_model",
]

#: Value of the optional ``format`` key of a model file.
MODEL_FORMAT = "drake_sparse.AffineLpvModel"
#: Value of the optional ``version`` key of a model file.
MODEL_VERSION = 1

_MATRICES = ("A", "Bu", "Bw", "Cz", "Du", "Dw")
_KEYS = set(_MATRICES) | {
    "rho_lower", "rho_upper", "parameter_names", "name", "format", "version",
}


class ModelFileError(ValueError):
    """A model file or dict that is not a valid LPV model (one line)."""


def _nested(path, value):
    """A nested list of numbers (or an ndarray) as a float array.

    Raises ModelFileError naming the first entry (by its index path) that is
    not a finite real number or whose list length differs from its siblings.
    """
    if isinstance(value, np.ndarray):
        if not np.issubdtype(value.dtype, np.number) or np.iscomplexobj(
            value
        ):
            raise ModelFileError(f"{path}: must hold real numbers")
        arr = value.astype(float)
        bad = np.argwhere(~np.isfinite(arr))
        if bad.size:
            idx = "".join(f"[{i}]" for i in bad[0])
            raise ModelFileError(
                f"{path}{idx}: not finite ({arr[tuple(bad[0])]})"
            )
        return arr
    if isinstance(value, bool) or value is None or isinstance(value, str):
        raise ModelFileError(f"{path}: must be a number, got {value!r}")
    if isinstance(value, int | float | np.integer | np.floating):
        v = float(value)
        if not math.isfinite(v):
            raise ModelFileError(f"{path}: not finite ({v})")
        return np.array(v)
    if not isinstance(value, list | tuple):
        raise ModelFileError(
            f"{path}: must be a list of numbers, got {type(value).__name__}"
        )
    items = [_nested(f"{path}[{i}]", v) for i, v in enumerate(value)]
    for i, item in enumerate(items[1:], start=1):
        if item.shape != items[0].shape:
            raise ModelFileError(
                f"{path}[{i}]: shape {item.shape} differs from "
                f"{path}[0] {items[0].shape} (ragged list)"
            )
    if not items:
        return np.zeros((0,))
    return np.stack(items)


def _vector(key, value):
    arr = _nested(f"key {key!r}", value)
    if arr.ndim != 1:
        raise ModelFileError(
            f"key {key!r}: must be a list of numbers, got an array of "
            f"shape {arr.shape}"
        )
    return arr


def _stack(key, value, p):
    """Coefficient stack (1 + p, rows, cols) of matrix ``key``."""
    path = f"key {key!r}"
    arr = _nested(path, value)
    if arr.ndim == 2 or (arr.ndim == 1 and arr.size == 0):
        # One matrix (constant in rho); [] is a 0 x 0 matrix.
        arr = arr.reshape((0, 0)) if arr.ndim == 1 else arr
        return np.concatenate([arr[None], np.zeros((p, *arr.shape))]), True
    if arr.ndim != 3:
        raise ModelFileError(
            f"{path}: must be a matrix (list of rows) or a list of 1 + p = "
            f"{1 + p} matrices, got an array of {arr.ndim} dimensions"
        )
    if arr.shape[0] != 1 + p:
        raise ModelFileError(
            f"{path}: {arr.shape[0]} coefficient matrices, expected 1 "
            f"(constant) or 1 + p = {1 + p} (p = {p} from 'rho_lower')"
        )
    return arr, False


def lpv_model_from_dict(d: Mapping[str, Any]) -> AffineLpvModel:
    """An :class:`AffineLpvModel` from a model-file dict, strictly checked.

    Parameters
    ----------
    d : dict
        The keys of the module docstring (values nested lists, numbers or
        numpy arrays).

    Returns
    -------
    AffineLpvModel

    Raises
    ------
    ModelFileError
        (a ValueError) naming the first bad key, index and shape.

    Examples
    --------
    >>> m = lpv_model_from_dict({"A": [[-1.0]], "Bu": [[1.0, 0.5]],
    ...     "Bw": [[1.0]], "Cz": [[1.0]], "Du": [[0.0, 0.0]], "Dw": [[0.0]]})
    >>> (m.nx, m.nu, m.num_params)
    (1, 2, 0)
    >>> lpv_model_from_dict({"A": [[-1.0]], "Bu": [[1.0, 0.5]],
    ...     "Bw": [[1.0]], "Cz": [[1.0]], "Du": [[0.0]], "Dw": [[0.0]]})
    Traceback (most recent call last):
    ...
    drake_sparse.model.model_file.ModelFileError: key 'Du': shape (1, 1), \
expected (1, 2) (nz = 1 from 'Cz', nu = 2 from 'Bu')
    """
    if not isinstance(d, Mapping):
        raise ModelFileError(
            f"a model must be a JSON object, got {type(d).__name__}"
        )
    unknown = sorted(set(d) - _KEYS)
    if unknown:
        raise ModelFileError(
            f"key {unknown[0]!r}: unknown (allowed: {sorted(_KEYS)})"
        )
    missing = [k for k in _MATRICES if k not in d]
    if missing:
        raise ModelFileError(f"key {missing[0]!r}: missing")
    if d.get("format", MODEL_FORMAT) != MODEL_FORMAT:
        raise ModelFileError(
            f"key 'format': {d['format']!r}, expected {MODEL_FORMAT!r}"
        )
    if d.get("version", MODEL_VERSION) != MODEL_VERSION:
        raise ModelFileError(
            f"key 'version': {d['version']!r}, this reader knows "
            f"{MODEL_VERSION}"
        )
    lo = _vector("rho_lower", d.get("rho_lower", []))
    hi = _vector("rho_upper", d.get("rho_upper", []))
    if lo.size != hi.size:
        raise ModelFileError(
            f"key 'rho_upper': {hi.size} entries, expected {lo.size} (as "
            "'rho_lower')"
        )
    bad = np.flatnonzero(~(lo < hi))
    if bad.size:
        j = int(bad[0])
        raise ModelFileError(
            f"key 'rho_lower'[{j}]: {lo[j]} is not below rho_upper[{j}] = "
            f"{hi[j]} (empty or inverted box)"
        )
    p = lo.size
    parsed = {k: _stack(k, d[k], p) for k in _MATRICES}
    stacks = {k: v[0] for k, v in parsed.items()}
    nx = stacks["A"].shape[1]
    nu = stacks["Bu"].shape[2]
    nw = stacks["Bw"].shape[2]
    nz = stacks["Cz"].shape[1]
    src = {"nx": "'A'", "nu": "'Bu'", "nw": "'Bw'", "nz": "'Cz'"}
    expected = {
        "A": ((nx, nx), ("nx", "nx")),
        "Bu": ((nx, nu), ("nx", "nu")),
        "Bw": ((nx, nw), ("nx", "nw")),
        "Cz": ((nz, nx), ("nz", "nx")),
        "Du": ((nz, nu), ("nz", "nu")),
        "Dw": ((nz, nw), ("nz", "nw")),
    }
    for k in _MATRICES:
        shape, dims = expected[k]
        for i, M in enumerate(stacks[k]):
            if M.shape != shape:
                why = ", ".join(
                    dict.fromkeys(f"{n} = {s} from {src[n]}"
                                  for n, s in zip(dims, shape, strict=True))
                )
                where = f"key {k!r}" + ("" if parsed[k][1] else f"[{i}]")
                raise ModelFileError(
                    f"{where}: shape {M.shape}, expected {shape} "
                    f"({why})"
                )
    names = d.get("parameter_names")
    if names is not None:
        if not isinstance(names, list | tuple | np.ndarray) or not all(
            isinstance(s, str | np.str_) for s in names
        ):
            raise ModelFileError("key 'parameter_names': must be strings")
        if len(names) != p:
            raise ModelFileError(
                f"key 'parameter_names': {len(names)} names for p = {p} "
                "parameters"
            )
    name = d.get("name", "")
    if not isinstance(name, str | np.str_):
        raise ModelFileError(f"key 'name': must be a string, got {name!r}")
    try:
        return AffineLpvModel(
            **{k: stacks[k] for k in _MATRICES},
            rho_lower=lo,
            rho_upper=hi,
            parameter_names=None if names is None else list(names),
            name=str(name),
        )
    except ValueError as e:  # pragma: no cover - checked above
        raise ModelFileError(str(e)) from None


def _read_npz(path):
    with np.load(path, allow_pickle=False) as z:
        d = {k: z[k] for k in z.files}
    for k in ("name", "format"):
        if k in d:
            d[k] = str(d[k])
    if "version" in d:
        d["version"] = int(d["version"])
    if "parameter_names" in d:
        d["parameter_names"] = [str(s) for s in d["parameter_names"]]
    return d


def load_lpv_model(path: str | os.PathLike) -> AffineLpvModel:
    """Reads an LPV model file (``.json``, or ``.npz`` with the same keys).

    A design file (:meth:`SparseDesign.save`) is accepted too: its
    ``model`` object is read.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    AffineLpvModel

    Raises
    ------
    ModelFileError
        (a ValueError) in one line naming the file and the first bad key.
    FileNotFoundError
        When ``path`` does not exist.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"model file {path}: no such file")
    try:
        if path.suffix.lower() == ".npz":
            try:
                d = _read_npz(path)
            except (OSError, ValueError) as e:
                raise ModelFileError(f"not a valid NPZ archive ({e})") from None
        else:
            try:
                d = json.loads(
                    path.read_text(encoding="utf-8"),
                    parse_constant=_refuse_constant,
                )
            except (json.JSONDecodeError, UnicodeDecodeError) as e:
                raise ModelFileError(f"not valid JSON ({e})") from None
            if isinstance(d, dict) and d.get("format") == (
                "drake_sparse.SparseDesign"
            ):
                d = d.get("model")
                if not isinstance(d, dict):
                    raise ModelFileError("key 'model': must be an object")
        return lpv_model_from_dict(d)
    except ModelFileError as e:
        raise ModelFileError(f"model file {path}: {e}") from None


def _refuse_constant(name):
    raise ModelFileError(f"{name} is not a finite number (not allowed)")


def save_lpv_model(
    model: AffineLpvModel, path: str | os.PathLike, *, overwrite: bool = False
) -> Path:
    """Writes ``model`` as a model file, atomically.

    Parameters
    ----------
    model : AffineLpvModel
    path : str or os.PathLike
        ``.npz`` for a NumPy archive, anything else for JSON (floats as
        Python's shortest round-trip repr, so loading gives the same arrays
        bit for bit).
    overwrite : bool, optional
        Replace an existing file (default: refuse).

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    FileExistsError
        When ``path`` exists and ``overwrite`` is false.
    """
    if not isinstance(model, AffineLpvModel):
        raise ValueError(
            f"model must be an AffineLpvModel, got {type(model).__name__}"
        )
    path = Path(path)
    if path.exists() and not overwrite:
        raise FileExistsError(
            f"{path} exists; pass overwrite=True to replace it"
        )
    d = {"format": MODEL_FORMAT, "version": MODEL_VERSION, **model.to_dict()}
    fd, tmp = tempfile.mkstemp(
        prefix=f".{path.name}.", suffix=".tmp", dir=path.parent
    )
    try:
        with os.fdopen(fd, "wb") as f:
            if path.suffix.lower() == ".npz":
                arrays: dict[str, Any] = {
                    k: np.asarray(v) for k, v in d.items()
                }
                arrays["parameter_names"] = np.array(
                    list(model.parameter_names), dtype=str
                ).reshape(-1)
                np.savez(f, **arrays)
            else:
                text = json.dumps(d, indent=1, allow_nan=False)
                f.write((text + "\n").encode("utf-8"))
            f.flush()
            os.fsync(f.fileno())
        mask = os.umask(0o022)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path
