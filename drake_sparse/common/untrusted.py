"""Untrusted input: user files read as bounded regular files, JSON parsed
without surprises, user text made safe for a terminal and for HTML.

Model files, design files, configs and sweep results come from users and
may be careless or hostile (a FIFO that blocks, ``/dev/zero`` that never
ends, 100,000 nested brackets, a 400-digit integer, a name carrying
terminal escape sequences). Everything here turns such input into a
one-line :class:`ValueError` naming the file, before any work, or into
text that cannot act on the terminal or the page that shows it.
"""

import html
import json
import os
import stat
import unicodedata
from pathlib import Path
from typing import Any

from drake_sparse.common.errors import InputFileError

__all__ = [
    "MAX_INPUT_BYTES",
    "MAX_JSON_INT_DIGITS",
    "for_html",
    "for_terminal",
    "parse_json",
    "read_input_bytes",
    "read_input_text",
    "show_value",
]

#: The largest input file read (bytes): far above any real model, design
#: or config file of this package (a 32-bar design file is a few MB),
#: far below what would exhaust memory.
MAX_INPUT_BYTES = 256 * 2**20

#: The most digits of an integer literal in a JSON input: any count, index
#: or version fits in 18 digits; a longer literal is an error, not an
#: ``OverflowError`` deep in numpy.
MAX_JSON_INT_DIGITS = 18


def _kind(mode):
    for test, name in (
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISFIFO, "a FIFO (named pipe)"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return name
    return "not a regular file"


def read_input_bytes(
    path: str | os.PathLike[str], *, what: str, limit: int = MAX_INPUT_BYTES
) -> bytes:
    """The bytes of a user's input file, refused unless it is a regular
    file of at most ``limit`` bytes.

    The file is opened without blocking (a FIFO would otherwise wait for a
    writer forever) and checked with ``fstat`` on the open descriptor, so
    what is read is what was checked.

    Parameters
    ----------
    path : str or os.PathLike
        The file (symbolic links are followed).
    what : str
        What the file is, for the message (``"model file"``).
    limit : int
        The largest size accepted, in bytes.

    Returns
    -------
    bytes

    Raises
    ------
    FileNotFoundError
        When ``path`` does not exist.
    ValueError
        When it is a directory, FIFO, device or socket, or larger than
        ``limit``; the message names the file and what it is.

    Examples
    --------
    >>> read_input_bytes("/dev/null", what="model file")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    drake_sparse.common.errors.InputFileError: model file /dev/null: a...
    """
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except FileNotFoundError:
        raise FileNotFoundError(f"{what} {path}: no such file") from None
    except IsADirectoryError:
        raise InputFileError(
            f"{what} {path}: a directory, not a regular file"
        ) from None
    except PermissionError:
        raise InputFileError(f"{what} {path}: not readable (permission "
                         "denied)") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = _kind(st.st_mode)
            raise InputFileError(f"{what} {path}: {kind}, not a regular file")
        if st.st_size > limit:
            raise InputFileError(
                f"{what} {path}: {st.st_size:,} bytes, more than the "
                f"{limit:,} accepted"
            )
        os.set_blocking(fd, True)
        with os.fdopen(fd, "rb") as f:
            fd = -1
            # One byte more than the limit: a file that grew after fstat.
            data = f.read(limit + 1)
    finally:
        if fd >= 0:
            os.close(fd)
    if len(data) > limit:
        raise InputFileError(
            f"{what} {path}: more than the {limit:,} bytes accepted"
        )
    return data


def read_input_text(
    path: str | os.PathLike[str], *, what: str, limit: int = MAX_INPUT_BYTES
) -> str:
    """The UTF-8 text of a user's input file (:func:`read_input_bytes`).

    Raises
    ------
    ValueError
        As :func:`read_input_bytes`, and when the file is not UTF-8 (the
        message gives the first bad byte and its offset).
    """
    raw = read_input_bytes(path, what=what, limit=limit)
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise InputFileError(
            f"{what} {path}: not UTF-8 text (byte 0x{raw[e.start]:02x} at "
            f"offset {e.start})"
        ) from None


def parse_json(text: str, *, source: str) -> Any:
    """Strict JSON from an untrusted text.

    Differs from ``json.loads`` in what it refuses, each with a one-line
    :class:`ValueError` that starts with ``source``: ``NaN`` and
    ``Infinity`` (not JSON), integer literals of more than
    :data:`MAX_JSON_INT_DIGITS` digits (``10**400`` would overflow every
    float conversion later), and nesting too deep for the parser
    (``RecursionError``).

    Parameters
    ----------
    text : str
        The JSON text.
    source : str
        What the text is, for the message (``"design file d.json"``).

    Examples
    --------
    >>> parse_json('{"a": [1, 2.5]}', source="x.json")
    {'a': [1, 2.5]}
    >>> parse_json("[" * 100000, source="x.json")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    drake_sparse.common.errors.InputFileError: x.json: not valid JSON...
    """

    def no_constants(name):
        raise InputFileError(f"{name} is not strict JSON")

    def bounded_int(literal):
        digits = len(literal.lstrip("-"))
        if digits > MAX_JSON_INT_DIGITS:
            raise InputFileError(
                f"an integer of {digits} digits (at most "
                f"{MAX_JSON_INT_DIGITS})"
            )
        return int(literal)

    try:
        return json.loads(
            text, parse_constant=no_constants, parse_int=bounded_int
        )
    except RecursionError:
        raise InputFileError(
            f"{source}: not valid JSON (nested too deeply)"
        ) from None
    except ValueError as e:
        # json.JSONDecodeError's message has line and column.
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise InputFileError(f"{source}: not valid JSON ({msg})") from None


def show_value(value: object, limit: int = 60) -> str:
    """``repr(value)`` cut to ``limit`` characters, for a message (a
    hostile key, string or pasted matrix must not make the line huge).

    Examples
    --------
    >>> show_value("x" * 100, limit=10)
    "'xxxxxx..."
    """
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def for_terminal(text: object) -> str:
    """``text`` with every control and format character escaped, so that
    printing it cannot move the cursor, clear the screen, set the window
    title or reorder the line (ANSI escapes, bidi overrides).

    Newlines and tabs are kept; any other character of Unicode category
    ``Cc`` or ``Cf`` becomes its Python escape (``\\x1b``, ``\\u202e``).

    Examples
    --------
    >>> for_terminal("wing\\x1b[2J\\x07")
    'wing\\\\x1b[2J\\\\x07'
    >>> for_terminal("two\\nlines")
    'two\\nlines'
    """
    text = str(text)
    if text.isprintable():
        return text
    out = []
    for ch in text:
        if ch in "\n\t" or unicodedata.category(ch) not in ("Cc", "Cf"):
            out.append(ch)
        else:
            out.append(repr(ch)[1:-1] if ch != "'" else ch)
    return "".join(out)


def for_html(text: object) -> str:
    """``text`` escaped for HTML text and attribute values (``&``, ``<``,
    ``>``, both quotes), with control characters escaped as by
    :func:`for_terminal`.

    Examples
    --------
    >>> for_html('<script>alert("x")</script>')
    '&lt;script&gt;alert(&quot;x&quot;)&lt;/script&gt;'
    """
    return html.escape(for_terminal(text), quote=True)
