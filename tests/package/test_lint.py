"""The code base is ruff-clean (rules in pyproject.toml)."""

import os
import shutil
import subprocess
import sys

import pytest

_ROOT = os.path.join(os.path.dirname(__file__), "..", "..")


def test_ruff_check():
    if shutil.which("ruff") is None:
        pytest.skip("ruff is not installed (it is in the [test] extra)")
    result = subprocess.run(
        [sys.executable, "-m", "ruff", "check", "."],
        cwd=_ROOT,
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stdout + result.stderr
