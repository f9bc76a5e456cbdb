"""JSON encoding of numbers and arrays for the design and study files.

Strict JSON has no NaN or Infinity; the files of this package write
non-finite floats as the strings ``"inf"``, ``"-inf"`` and ``"nan"`` and
numpy scalars and arrays as plain numbers and (nested) lists, so that
``json.dumps(encode(v), allow_nan=False)`` always works and
``decode(json.loads(text))`` gives the numbers back (arrays come back as
lists).
"""

import math

import numpy as np

__all__ = ["decode", "encode"]

_NON_FINITE = ("inf", "-inf", "nan")


def encode(value):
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


def decode(value):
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
