"""Safe output paths: check before the work, never remove a user's files.

The command line and the study write only where these checks allow, and
check before any design or study work starts, so a bad path costs seconds,
not the run:

- :func:`check_output_file` for one output file (a design file): the
  folder must exist and be writable, the path must not be a folder, and an
  existing file is replaced only if ``may_replace`` recognises it as ours;
- :func:`check_output_dir` for an output folder (the study): a new or
  empty folder, or an earlier study output (recognised by the marker file
  :data:`MARKER`) when ``overwrite`` is given, and never the current
  folder, one of its parents, ``/`` or the home folder;
- :func:`make_work_dir`, :func:`write_marker` and :func:`publish_dir`: the
  atomic swap. The output is built in a hidden sibling folder and renamed
  into place only once everything succeeded; an earlier output is removed
  file by file from the marker's list, so nothing the tool did not write is
  ever deleted.

Symbolic links are followed: a linked output file or folder is written
through the link (the file or folder it points to is replaced, the link is
kept), and the path rules apply to where the link points.
"""

import json
import os
import shutil
import tempfile
from collections.abc import Callable
from typing import Any, NoReturn

from drake_sparse.common.errors import OutputPathError
from drake_sparse.common.interrupt import deferred_signals, notify

__all__ = [
    "MARKER",
    "MARKER_FORMAT",
    "check_output_dir",
    "check_output_file",
    "discard_work_dir",
    "make_work_dir",
    "publish_dir",
    "read_marker",
    "write_marker",
]

# The marker file a study writes into its output folder; only a folder
# holding it (and nothing the marker does not list) may be replaced.
MARKER = ".drake_sparse_study.json"
MARKER_FORMAT = "drake_sparse.study-output"
MARKER_VERSION = 1




def _fail(arg_name: str, path: str | os.PathLike[str], why: str) -> NoReturn:
    raise OutputPathError(f"{arg_name} {os.fspath(path)!r}: {why}")


# The temporary names beside an output add at most this many bytes to its
# name: common.files' ".NAME.XXXXXXXX.tmp" (a file written atomically,
# common.files.TEMP_NAME_EXTRA) and mkdtemp's ".NAME.tmp-XXXXXXXX" (the
# study's work folder).
TEMP_NAME_EXTRA = 16


def check_parent_writable(
    arg_name: str, path: str | os.PathLike[str], parent: str | os.PathLike[str]
) -> None:
    """Refuses (:class:`OutputPathError` naming ``arg_name`` and ``path``)
    unless ``parent`` is an existing folder a file can be created in."""
    if not os.path.isdir(parent):
        _fail(arg_name, path, f"the folder {parent} does not exist")
    # Try it: os.access says yes to root even where a write then fails
    # (/proc, read-only bind mounts, an immutable folder).
    try:
        fd, probe = tempfile.mkstemp(prefix=".drake-sparse-probe-",
                                     dir=parent)
    except OSError as e:
        _fail(arg_name, path, f"cannot write into {parent}: {e.strerror}")
    os.close(fd)
    os.unlink(probe)


def _check_name_fits(arg_name, path, folder, name, extra):
    """Refuses ``name`` if it, or its temporary name (``extra`` bytes
    longer), is too long for the file system of ``folder``."""
    try:
        limit = os.pathconf(folder, "PC_NAME_MAX")
    except (OSError, ValueError):
        limit = 255  # (the limit of every common Linux file system)
    size = len(os.fsencode(name))
    if size + extra > limit:
        _fail(
            arg_name,
            path,
            f"the name is {size} bytes; with the temporary name written "
            f"first ({size + extra} bytes) it exceeds this file system's "
            f"limit of {limit} bytes; give a name of at most "
            f"{limit - extra} bytes",
        )


def check_output_file(
    path: str | os.PathLike[str],
    arg_name: str = "path",
    *,
    may_replace: Callable[[str], bool] | None = None,
) -> str:
    """Checks that ``path`` can take one output file; returns where to write.

    Parameters
    ----------
    path : str or os.PathLike
        The output file. A trailing ``/`` is refused (it names a folder, not
        a file). A symbolic link is followed: the returned path is its
        target, so the link is kept and its target replaced.
    arg_name : str
        How the error names the argument, e.g. ``"--output"``.
    may_replace : callable or None
        ``may_replace(path) -> bool`` for an existing file: True if it may
        be replaced (e.g. an earlier design file). None refuses every
        existing file.

    Returns
    -------
    str
        The absolute path to write (symbolic links resolved).

    Raises
    ------
    OutputPathError
        A ``ValueError`` naming the argument, the path and the reason.

    Examples
    --------
    >>> import tempfile, os
    >>> d = tempfile.mkdtemp()
    >>> check_output_file(os.path.join(d, "a.json")) == os.path.realpath(
    ...     os.path.join(d, "a.json"))
    True
    >>> check_output_file(d, "--output")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    drake_sparse.common.errors.OutputPathError: --output '...': is a...
    """
    raw = os.fspath(path)
    if not raw:
        _fail(arg_name, raw, "is empty; give a file name")
    if raw.endswith(os.sep) or (os.altsep and raw.endswith(os.altsep)):
        _fail(
            arg_name,
            raw,
            "ends with a '/', so it names a folder; give a file name, e.g. "
            f"{os.path.join(raw, 'design.json')}",
        )
    real = os.path.realpath(os.path.abspath(raw))
    if os.path.isdir(real):
        _fail(
            arg_name,
            raw,
            "is a folder; give a file name, e.g. "
            f"{os.path.join(raw, 'design.json')}",
        )
    if os.path.lexists(real):
        if not os.path.isfile(real):
            _fail(arg_name, raw, "exists and is not a regular file")
        if may_replace is None or not may_replace(real):
            _fail(
                arg_name,
                raw,
                "exists and was not written by drake-sparse; not replacing "
                "it (choose another name)",
            )
    check_parent_writable(arg_name, raw, os.path.dirname(real))
    _check_name_fits(arg_name, raw, os.path.dirname(real),
                     os.path.basename(real), TEMP_NAME_EXTRA)
    return real


def read_marker(folder: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The marker of a study output folder, or None if it has none.

    Returns the marker's dict only if it is a valid marker of this format
    (a JSON object with ``format`` :data:`MARKER_FORMAT` and a list of
    ``files``); a missing, unreadable or foreign marker gives None.
    """
    try:
        with open(os.path.join(folder, MARKER), encoding="utf-8") as f:
            data = json.load(f)
    except (OSError, ValueError):
        return None
    if (
        not isinstance(data, dict)
        or data.get("format") != MARKER_FORMAT
        or not isinstance(data.get("files"), list)
        or not all(isinstance(n, str) for n in data["files"])
    ):
        return None
    return data


def protected(real: str) -> str | None:
    """Why ``real`` (a resolved path) may never be an output folder."""
    cwd = os.path.realpath(os.getcwd())
    if os.path.commonpath([real, cwd]) == real:
        if real == cwd:
            return "is the current folder"
        return f"is a parent of the current folder ({cwd})"
    home = os.path.realpath(os.path.expanduser("~"))
    if real == home:
        return "is the home folder"
    return None


def check_output_dir(
    path: str | os.PathLike[str],
    arg_name: str = "output_dir",
    *,
    overwrite: bool = False,
    work_dir: bool = True,
) -> str:
    """Checks that ``path`` may become an output folder; returns it resolved.

    Allowed: a folder that does not exist yet (its parent must), an empty
    folder, and, with ``overwrite``, an earlier study output: a folder with
    the marker file :data:`MARKER` and no file the marker does not list.
    Never allowed: the current folder or any of its parents (so not ``/``),
    the home folder, a file. Symbolic links are resolved first.

    Parameters
    ----------
    path : str or os.PathLike
    arg_name : str
        How the error names the argument, e.g. ``"--output"``.
    overwrite : bool
        Allow replacing an earlier study output.
    work_dir : bool
        Whether the output is built in a sibling work folder
        (:func:`make_work_dir`), whose name is longer than ``path``'s.

    Returns
    -------
    str
        The absolute, resolved folder.

    Raises
    ------
    OutputPathError
        A ``ValueError`` naming the argument, the path and the reason.

    Examples
    --------
    >>> check_output_dir(".", "--output")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    drake_sparse.common.errors.OutputPathError: --output '.': is the...
    """
    raw = os.fspath(path)
    if not raw:
        _fail(arg_name, raw, "is empty; give a folder name, e.g. study_out")
    real = os.path.realpath(os.path.abspath(raw))
    why = protected(real)
    if why:
        _fail(
            arg_name,
            raw,
            f"{why}; it can never be an output folder (give a new "
            "folder, e.g. study_out)",
        )
    if os.path.lexists(real) and not os.path.isdir(real):
        _fail(arg_name, raw, "exists and is not a folder")
    if os.path.isdir(real):
        entries = set(os.listdir(real))
        if entries:
            marker = read_marker(real) if MARKER in entries else None
            if marker is None:
                hint = (
                    "--overwrite replaces only an earlier study output"
                    if overwrite
                    else "give a new or empty folder"
                )
                _fail(
                    arg_name,
                    raw,
                    "is a non-empty folder that is not a drake-sparse study "
                    f"output (no {MARKER}); not touching it ({hint})",
                )
            if not overwrite:
                _fail(
                    arg_name,
                    raw,
                    "holds an earlier study output; pass --overwrite to "
                    "replace it, or give another folder",
                )
            extra = sorted(entries - set(marker["files"]) - {MARKER})
            if extra:
                shown = ", ".join(extra[:3]) + (", ..." if len(extra) > 3
                                                 else "")
                _fail(
                    arg_name,
                    raw,
                    f"holds an earlier study output plus files the study "
                    f"did not write ({shown}); move them away first",
                )
    check_parent_writable(arg_name, raw, os.path.dirname(real))
    if os.path.isdir(real):
        # An existing folder is written into or renamed: the parent's
        # permission is not enough (an immutable folder, a read-only
        # mount point).
        check_parent_writable(arg_name, raw, real)
    _check_name_fits(arg_name, raw, os.path.dirname(real),
                     os.path.basename(real),
                     TEMP_NAME_EXTRA if work_dir else 0)
    return real


def make_work_dir(target: str) -> str:
    """A new hidden sibling folder of ``target`` to build the output in.

    Registered for removal if the process is interrupted; pass it to
    :func:`publish_dir` or :func:`discard_work_dir`.
    """
    parent, name = os.path.split(target)
    work = tempfile.mkdtemp(prefix=f".{name}.tmp-", dir=parent)
    # mkdtemp makes it 0700; give it the usual mode of a new folder.
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(work, 0o777 & ~umask)
    # The supervisor removes it if this process is killed.
    notify("work", work)
    return work


def discard_work_dir(work: str) -> None:
    """Removes a work folder of :func:`make_work_dir` (never raises)."""
    shutil.rmtree(work, ignore_errors=True)
    notify("gone", work)


def write_marker(work: str, **info: Any) -> None:
    """Writes the marker into ``work``, listing every file now in it."""
    files = sorted(n for n in os.listdir(work) if n != MARKER)
    data = dict(
        format=MARKER_FORMAT, version=MARKER_VERSION, files=files, **info
    )
    with open(os.path.join(work, MARKER), "w", encoding="utf-8") as f:
        json.dump(data, f, indent=1)
        f.write("\n")


def _remove_listed(folder):
    """Removes the files the marker of ``folder`` lists, then the folder.

    Returns True if the folder is gone; anything unlisted stays.
    """
    marker = read_marker(folder) or {"files": []}
    for name in [*marker["files"], MARKER]:
        p = os.path.join(folder, name)
        if os.path.basename(name) == name and os.path.isfile(p):
            os.unlink(p)
    try:
        os.rmdir(folder)
    except OSError:
        return False
    return True


def publish_dir(
    work: str,
    target: str | os.PathLike[str],
    arg_name: str = "output_dir",
    *,
    overwrite: bool = False,
) -> str | None:
    """Moves the finished ``work`` folder to ``target``.

    ``target`` is checked again (:func:`check_output_dir`), since the run
    may have taken long. An earlier study output there is moved aside and
    then removed file by file from its marker's list; ``rename`` itself
    replaces at most an empty folder.

    Returns
    -------
    str or None
        None, or a hidden folder left beside ``target`` that still holds
        files the earlier output's marker did not list (a race: they were
        not there at the check).
    """
    target = check_output_dir(target, arg_name, overwrite=overwrite)
    left = None
    # No interrupt between the renames: either the old or the new output
    # is in place, never neither.
    with deferred_signals():
        if os.path.isdir(target) and os.listdir(target):
            parent = os.path.dirname(target)
            old = tempfile.mkdtemp(prefix=".study-old-", dir=parent)
            os.rename(target, os.path.join(old, "prev"))
            try:
                os.rename(work, target)
            except BaseException:
                os.rename(os.path.join(old, "prev"), target)
                os.rmdir(old)
                raise
            notify("gone", work)
            if _remove_listed(os.path.join(old, "prev")):
                os.rmdir(old)
            else:
                left = old
        else:
            os.rename(work, target)
            notify("gone", work)
    return left
