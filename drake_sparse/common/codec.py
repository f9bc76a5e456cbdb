"""JSON encoding of numbers and arrays for the design and study files.

Strict JSON has no NaN or Infinity; the files of this package write
non-finite floats as the strings ``"inf"``, ``"-inf"`` and ``"nan"`` and
numpy scalars and arrays as plain numbers and (nested) lists, so that
``json.dumps(encode(v), allow_nan=False)`` always works and
``decode(json.loads(text))`` gives the numbers back (arrays come back as
lists).
"""

import hashlib
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["decode", "encode", "fingerprint"]

_NON_FINITE = ("inf", "-inf", "nan")


def encode(value: object) -> Any:
    """A JSON-ready copy of ``value``.

    Parameters
    ----------
    value : object
        Dicts (keys become strings), lists, tuples, numpy arrays and
        scalars, Python numbers, strings, None; anything else is returned
        unchanged (``json.dumps`` then rejects it).

    Returns
    -------
    object
        The same structure with lists for arrays and tuples, Python
        ``bool``/``int``/``float`` for numpy scalars, and the strings
        ``"inf"``, ``"-inf"``, ``"nan"`` for non-finite floats.

    Examples
    --------
    >>> encode({"a": np.array([1.0, np.inf]), "b": np.int64(3)})
    {'a': [1.0, 'inf'], 'b': 3}
    """
    if isinstance(value, dict):
        return {str(k): encode(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [encode(v) for v in value]
    if isinstance(value, np.ndarray):
        return encode(value.tolist())
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        v = float(value)
        if math.isfinite(v):
            return v
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    return value


def decode(value: Any) -> Any:
    """Inverse of :func:`encode`: the strings ``"inf"``, ``"-inf"``,
    ``"nan"`` become floats again, everywhere in dicts and lists.

    Examples
    --------
    >>> decode({"a": [1.0, "inf"], "b": "text"})
    {'a': [1.0, inf], 'b': 'text'}
    """
    if isinstance(value, dict):
        return {k: decode(v) for k, v in value.items()}
    if isinstance(value, list):
        return [decode(v) for v in value]
    if isinstance(value, str) and value in _NON_FINITE:
        return float(value)
    return value


def fingerprint(array: ArrayLike) -> str:
    """SHA-256 of a float array's shape and float64 values, as hex.

    Identical for arrays that are equal bit for bit (whatever their
    memory layout or dtype before conversion to float64), so it detects any
    edit of numbers that round-trip exactly through the JSON files (as the
    design file's do). A check against corruption and accidental edits, not
    a signature: anyone can recompute it.

    Examples
    --------
    >>> fingerprint([1.0, 2.0]) == fingerprint(np.array([1, 2]))
    True
    >>> fingerprint([1.0, 2.0]) == fingerprint([1.0, 2.0 + 1e-15])
    False
    """
    a = np.ascontiguousarray(np.asarray(array, dtype="<f8"))
    h = hashlib.sha256(repr(a.shape).encode("ascii"))
    h.update(a.tobytes())
    return h.hexdigest()
