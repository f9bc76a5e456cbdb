"""Smoke tests: the example programs run to the end in a temporary folder."""

import os
import subprocess
import sys

import pytest

_EXAMPLES = os.path.join(os.path.dirname(__file__), "..", "..", "examples")


@pytest.mark.parametrize(
    "script, args",
    [("compose_diagram.py", ["--duration", "5"])],
)
def test_example_runs(script, args, tmp_path):
    # Import this checkout's package, not an installed one.
    env = dict(os.environ)
    env["PYTHONPATH"] = os.path.abspath(os.path.join(_EXAMPLES, ".."))
    result = subprocess.run(
        [sys.executable, os.path.join(_EXAMPLES, script), *args],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    assert result.returncode == 0, result.stderr
    # The pruned actuators of the design print an exact zero peak.
    lines = [ln for ln in result.stdout.splitlines() if "peak |u|" in ln]
    assert len(lines) == 5
    # The design prunes (regression: actuators 2 and 5 of the LTI wing at
    # gamma0 = 0.15, sqrt(gamma_UB) = 14), so the check below is not empty.
    assert sum("(pruned)" in ln for ln in lines) >= 1
    for ln in lines:
        if "(pruned)" in ln:
            assert ln.endswith("= 0 N"), ln
