"""Files the tool writes: atomically, so that no reader (or an interrupted
run) ever sees a half-written design, model, figure or sweep state.

:func:`atomic_write` gives a temporary file in the destination's folder;
when the block ends it is flushed to disk (``fsync``), given the usual mode
(``0666`` less the umask: ``mkstemp`` creates ``0600``) and moved over the
destination with ``os.replace``, which is atomic on POSIX; on any error,
interrupts included, the temporary file is removed and the destination is
untouched. The temporary name is the destination's with at most
:data:`TEMP_NAME_EXTRA` more characters (the output checks reserve them).
"""

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

__all__ = ["TEMP_NAME_EXTRA", "atomic_write", "umask"]

#: How many characters a temporary name adds to the destination's
#: (``.<name>.`` + 8 random characters + ``.tmp``).
TEMP_NAME_EXTRA = 14


def umask() -> int:
    """The process umask (read by setting and restoring it)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextmanager
def atomic_write(
    path: str | os.PathLike[str], mode: str = "w"
) -> Iterator[IO[Any]]:
    """Writes ``path`` atomically (see the module docstring).

    Parameters
    ----------
    path : str or os.PathLike
        The destination; its folder must exist.
    mode : {"w", "wb"}
        Text (UTF-8) or bytes.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "a.txt"
    >>> with atomic_write(p) as f:
    ...     _ = f.write("hello")
    >>> p.read_text()
    'hello'
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(
        prefix=f".{path.name}.", suffix=".tmp", dir=path.parent
    )
    try:
        encoding = None if "b" in mode else "utf-8"
        with os.fdopen(fd, mode, encoding=encoding) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~umask())
        os.replace(tmp, path)
    except BaseException:
        if os.path.lexists(tmp):
            os.unlink(tmp)
        raise
