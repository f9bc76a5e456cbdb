"""`drake-sparse study -o`: never removes anything the tool did not write.

Real subprocess runs on a temporary folder holding a user's files (issue 7,
item 1: before the marker, `-o .` and `-o ""` deleted every file in the
current folder and `-o DIR` deleted unrelated files in DIR).
"""

import json
import os

import pytest
from cli_runs import TINY, run_cli

from drake_sparse.common.errors import OutputPathError
from drake_sparse.workflows.output import (
    MARKER,
    check_output_dir,
    check_output_file,
)


def user_files(folder):
    """A folder with a user's work in it; returns {relative path: text}."""
    folder.mkdir(exist_ok=True)
    (folder / "thesis.tex").write_text("\\documentclass{article}\n")
    (folder / "src").mkdir()
    (folder / "src" / "a.py").write_text("print(1)\n")
    return snapshot(folder)


def snapshot(folder):
    return {
        str(p.relative_to(folder)): p.read_text()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def assert_one_line_error(proc, *needles):
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


@pytest.mark.parametrize("output", [".", ""])
def test_cwd_and_empty_output_are_refused(tmp_path, output):
    before = user_files(tmp_path)
    proc = run_cli(["study", "-o", output, *TINY], cwd=tmp_path)
    assert_one_line_error(proc, "--output", repr(output))
    assert snapshot(tmp_path) == before
    assert sorted(os.listdir(tmp_path)) == ["src", "thesis.tex"]


def test_unrelated_folder_is_refused_even_with_overwrite(tmp_path):
    before = user_files(tmp_path / "mine")
    for extra in ([], ["--overwrite"]):
        proc = run_cli(["study", "-o", "mine", *TINY, *extra], cwd=tmp_path)
        line = assert_one_line_error(proc, "'mine'", "not a drake-sparse")
        if extra:
            assert "--overwrite replaces only" in line
        assert snapshot(tmp_path / "mine") == before
    assert os.listdir(tmp_path) == ["mine"]  # no temporary folder left


def test_previous_output_needs_overwrite(tmp_path):
    proc = run_cli(["study", "-o", "out", *TINY], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    out = tmp_path / "out"
    marker = json.loads((out / MARKER).read_text())
    assert marker["format"] == "drake_sparse.study-output"
    assert set(marker["files"]) | {MARKER} == set(os.listdir(out))
    assert "summary.json" in marker["files"]
    first = (out / "summary.json").read_text()

    proc = run_cli(["study", "-o", "out", *TINY], cwd=tmp_path)
    assert_one_line_error(proc, "earlier study output", "--overwrite")
    assert (out / "summary.json").read_text() == first

    # A file the user put into the output: --overwrite refuses, it stays.
    (out / "notes.txt").write_text("mine\n")
    proc = run_cli(["study", "-o", "out", *TINY, "--overwrite"], cwd=tmp_path)
    assert_one_line_error(proc, "notes.txt")
    (out / "notes.txt").unlink()

    proc = run_cli(["study", "-o", "out", *TINY, "--overwrite"], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    # Replaced (the wall time in the summary differs between runs).
    assert (out / "summary.json").read_text() != first
    assert os.listdir(tmp_path) == ["out"]


def test_parents_and_home_are_refused(tmp_path, monkeypatch):
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    home = tmp_path / "home"
    home.mkdir()
    (tmp_path / "link").symlink_to(work)
    monkeypatch.chdir(work)
    monkeypatch.setenv("HOME", str(home))
    for output, why in [
        ("..", "is a parent of the current folder"),
        (str(tmp_path), "is a parent of the current folder"),
        ("/", "is a parent of the current folder"),
        (str(home), "is the home folder"),
        (str(tmp_path / "link"), "is the current folder"),  # resolved
    ]:
        with pytest.raises(OutputPathError, match=why):
            check_output_dir(output, "--output", overwrite=True)
    assert os.listdir(home) == []


def test_output_dir_paths(tmp_path):
    # A new folder (with or without a trailing slash), an empty folder and
    # a link to a new folder are fine and come back resolved.
    real = os.path.realpath(tmp_path)
    assert check_output_dir(tmp_path / "new") == os.path.join(real, "new")
    assert check_output_dir(f"{tmp_path}/new/") == os.path.join(real, "new")
    (tmp_path / "empty").mkdir()
    assert check_output_dir(tmp_path / "empty") == os.path.join(real, "empty")
    (tmp_path / "ln").symlink_to(tmp_path / "target")
    assert check_output_dir(tmp_path / "ln") == os.path.join(real, "target")
    with pytest.raises(OutputPathError, match="does not exist"):
        check_output_dir(tmp_path / "missing" / "out")
    (tmp_path / "f").write_text("x")
    with pytest.raises(OutputPathError, match="not a folder"):
        check_output_dir(tmp_path / "f")


def test_output_file_paths(tmp_path):
    real = os.path.realpath(tmp_path)
    assert check_output_file(tmp_path / "d.json") == os.path.join(
        real, "d.json"
    )
    for bad, why in [
        ("", "is empty"),
        (f"{tmp_path}/newdir/", "ends with a '/'"),
        (str(tmp_path), "is a folder"),
        (f"{tmp_path}/missing/d.json", "does not exist"),
        ("/proc/x.json", "cannot write into /proc"),
    ]:
        with pytest.raises(OutputPathError, match=why):
            check_output_file(bad, "--output")
    (tmp_path / "thesis.tex").write_text("x")
    with pytest.raises(OutputPathError, match="not written by drake-sparse"):
        check_output_file(tmp_path / "thesis.tex", "--output")
    ok = check_output_file(
        tmp_path / "thesis.tex", "--output", may_replace=lambda p: True
    )
    assert ok == os.path.join(real, "thesis.tex")
    # A link is written through: the target comes back.
    (tmp_path / "link.json").symlink_to(tmp_path / "runs.json")
    assert check_output_file(tmp_path / "link.json") == os.path.join(
        real, "runs.json"
    )


def test_link_and_empty_folder_outputs(tmp_path, capsys):
    # In-process (no supervisor). A link to a new folder is written through
    # (the link stays); an empty folder is replaced by the output.
    from drake_sparse.cli.main import main

    (tmp_path / "link").symlink_to(tmp_path / "target")
    (tmp_path / "empty").mkdir()
    for output in ("link", "empty"):
        assert main(["study", "-o", str(tmp_path / output), *TINY]) == 0
    assert (tmp_path / "link").is_symlink()
    for folder in ("target", "empty"):
        marker = json.loads((tmp_path / folder / MARKER).read_text())
        assert set(os.listdir(tmp_path / folder)) == {
            MARKER, *marker["files"]
        }
    assert sorted(os.listdir(tmp_path)) == ["empty", "link", "target"]
    capsys.readouterr()
