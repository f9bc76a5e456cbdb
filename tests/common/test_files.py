"""common.files.atomic_write: all or nothing."""

import os

import pytest

from drake_sparse.common.files import TEMP_NAME_EXTRA, atomic_write, umask


def test_an_error_leaves_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "design.json"
    path.write_text("the user's earlier version")
    with pytest.raises(RuntimeError, match="half-way"):
        with atomic_write(path) as f:
            f.write("half")
            raise RuntimeError("half-way")
    assert path.read_text() == "the user's earlier version"
    assert sorted(os.listdir(tmp_path)) == ["design.json"]


def test_the_new_file_has_the_usual_mode_and_a_bounded_temp_name(tmp_path):
    path = tmp_path / "m.npz"
    seen = []
    with atomic_write(path, "wb") as f:
        seen = [n for n in os.listdir(tmp_path) if n != "m.npz"]
        f.write(b"\x00\x01")
    assert path.read_bytes() == b"\x00\x01"
    # mkstemp makes 0600; the file gets 0666 less the umask, as open() does.
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask()
    (temp,) = seen
    assert len(temp) - len(path.name) == TEMP_NAME_EXTRA
