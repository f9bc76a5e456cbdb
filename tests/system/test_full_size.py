"""Full-size system test: the CLI's design command on the 32-vertex LPV
wing, then the design on the nonlinear plant.

One LMI solve of the 5-bar LPV wing (32 vertices, nx = 10) takes about
20 s of CPU here, so the reweighting is capped at one iteration (the
unweighted solve, then the final solve on the kept actuators); the whole
test takes about a minute. Marked slow; it runs in the default suite.
"""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drake_sparse import DisturbanceConfig, SparseDesign, metrics, simulate
from drake_sparse.wing.closed_loop import (
    build_wing_closed_loop,
    linearize_wing_closed_loop,
)

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_cli_design_on_the_lpv_wing_then_the_nonlinear_loop(tmp_path):
    out = tmp_path / "design.json"
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT)
    result = subprocess.run(
        [sys.executable, "-m", "drake_sparse.cli", "design",
         "--model", "lpv", "--norm", "hinf", "--gamma0", "0.15",
         "--sqrt-gamma-ub", "14", "--max-iterations", "1",
         "--output", str(out)],
        capture_output=True, text=True, env=env, cwd=tmp_path, timeout=900,
    )  # fmt: skip
    assert result.returncode == 0, result.stdout + result.stderr
    assert "32 vertices" in result.stdout
    design = SparseDesign.load(out)
    assert design.model.vertices().shape == (32, 5)
    assert design.certificate.passed
    # Independently of the certificate: the closed loop frozen at every
    # vertex is stable (max real part of the eigenvalues < 0).
    for rho in design.model.vertices():
        Acl, *_ = design.model.evaluate(rho).closed_loop(design.gain(rho))
        assert np.max(np.linalg.eigvals(Acl).real) < 0.0
    # On the nonlinear wing: the linearisation at rest is A0 + Bu K0, and
    # the free decay from 0.1 rad shrinks below a tenth of the initial
    # deflection within 9 s (a requirement on any useful design: an e-fold
    # time under 4 s; the undamped open loop keeps its full swing).
    lin = linearize_wing_closed_loop(design=design)
    frozen = design.model.evaluate(np.zeros(5))
    np.testing.assert_allclose(
        lin.A(), frozen.A + frozen.Bu @ design.gain(np.zeros(5)), atol=1e-8
    )
    quiet = DisturbanceConfig(noise_amplitude=0.0, gust_amplitude=0.0)
    tr = simulate(
        build_wing_closed_loop(design=design, disturbance=quiet),
        duration=10.0,
    )
    slowest = np.max(np.linalg.eigvals(lin.A()).real)
    assert slowest < 0.0
    tail = np.max(np.abs(tr.q[tr.t >= 9.0]))
    assert tail < 0.1 * 0.1, (tail, slowest)
    m = metrics(tr, design=design)
    assert m["pruned_peak_u"] == 0.0
