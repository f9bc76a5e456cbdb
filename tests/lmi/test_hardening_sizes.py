"""Issue 15 (hardening, second round), defects 9 and 19: sizes.

9: a 40-parameter model file hung at "reading the model file" (the CLI
listed 2**40 vertices to print their count); the vertex form now refuses
above MAX_VERTEX_PARAMETERS. 19: no size check before large programs (nx =
300 asked for 30 GiB, nx = 5000 for PiB, --num-bars 500 for TiB after 18 s
of model building); the program's memory is now estimated and refused
before it is built.

The refusals are real subprocess runs of the command line, started
together (each mostly imports pydrake) and checked one per test.
"""

import os
import signal
import subprocess
import sys
import threading
import time
import tracemalloc

import numpy as np
import pytest
from cli_runs import ROOT
from conftest import two_oscillators

from drake_sparse.common.errors import ProgramTooLargeError
from drake_sparse.lmi.formulations import (
    MAX_VERTEX_PARAMETERS,
    MEMORY_LIMIT_ENV,
    build_lmi_problem,
    estimate_program_bytes,
    resolve_formulation,
)
from drake_sparse.lmi.multiplier import multiplier_program_size
from drake_sparse.lmi.synthesis import solve_sparse_lmi
from drake_sparse.lmi.vertex import vertex_program_size
from drake_sparse.model.lpv import AffineLpvModel
from drake_sparse.model.model_file import save_lpv_model
from drake_sparse.model.parameter_factors import parameter_factors

# The CPU time a refusal may take [s] (user + system, of the CLI's
# processes: load-independent on a shared machine): the runs import
# pydrake, about 4 s; the 500-bar model building alone took 18 s.
_QUICK_CPU = 15
# Wall-time guard against a hang [s] (generous: the machine is shared).
_HANG = 180


def _model(nx, p, nu=1, nz=None):
    """A stable plant with p rank-1 parameters (nz = nx + nu by default)."""
    rng = np.random.default_rng(0)
    A0 = -np.eye(nx) + 0.1 * rng.standard_normal((nx, nx))
    e = np.eye(nx)
    A = [A0] + [0.01 * np.outer(e[j % nx], e[(j + 1) % nx])
                for j in range(p)]
    Cz = np.vstack([np.eye(nx), np.zeros((nu, nx))])
    Du = np.vstack([np.zeros((nx, nu)), np.eye(nu)])
    if nz is not None:
        Cz, Du = rng.standard_normal((nz, nx)), np.zeros((nz, nu))
    return AffineLpvModel(
        A=A if p else A0, Bu=rng.standard_normal((nx, nu)),
        Bw=e[:, :1], Cz=Cz, Du=Du, Dw=np.zeros((Cz.shape[0], 1)),
        rho_lower=[0.0] * p, rho_upper=[1.0] * p)


def _start(args, cwd):
    return subprocess.Popen(
        [sys.executable, "-m", "drake_sparse.cli", *args], cwd=cwd,
        env=dict(os.environ, PYTHONPATH=ROOT), stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True)


def _finish(proc):
    """``(returncode, stdout, stderr, cpu)``: waited for with wait4, so
    ``cpu`` is the run's own CPU time (its supervised worker included)."""
    text = {}

    def read(name, stream):
        text[name] = stream.read()

    readers = [threading.Thread(target=read, args=(k, getattr(proc, k)),
                                daemon=True) for k in ("stdout", "stderr")]
    for t in readers:
        t.start()
    deadline = time.monotonic() + _HANG
    while True:
        pid, status, ru = os.wait4(proc.pid, os.WNOHANG)
        if pid:
            break
        if time.monotonic() > deadline:
            proc.kill()
            pid, status, ru = os.wait4(proc.pid, 0)
            break
        time.sleep(0.05)
    proc.returncode = os.waitstatus_to_exitcode(status)
    for t in readers:
        t.join(timeout=_HANG)
    return (proc.returncode, text.get("stdout", ""), text.get("stderr", ""),
            ru.ru_utime + ru.ru_stime)


@pytest.fixture(scope="module")
def refusals(tmp_path_factory):
    """``{name: (returncode, stdout, stderr, cpu, folder)}`` of the
    refused CLI runs, run concurrently."""
    root = tmp_path_factory.mktemp("sizes")
    save_lpv_model(_model(2, 40), root / "p40.json")
    save_lpv_model(_model(300, 0), root / "nx300.json")
    # nx = 5000: a compressed archive of mostly zeros (0.3 MB on disk).
    nx = 5000
    np.savez_compressed(
        root / "nx5000.npz", A=-np.eye(nx), Bu=np.eye(nx)[:, :1],
        Bw=np.eye(nx)[:, :1], Cz=np.eye(nx)[:1], Du=np.ones((1, 1)),
        Dw=np.zeros((1, 1)), rho_lower=np.zeros(0), rho_upper=np.zeros(0))
    runs = {
        "vertices40": ["--model-file", "../p40.json", "--formulation",
                       "vertices"],
        "nx300": ["--model-file", "../nx300.json"],
        "nx5000": ["--model-file", "../nx5000.npz"],
        "bars500": ["--num-bars", "500"],
    }
    procs = {}
    for name, args in runs.items():
        folder = root / name
        folder.mkdir()
        procs[name] = (_start(["design", *args, "-o", "out.json"], folder),
                       folder)
    return {name: (*_finish(proc), folder)
            for name, (proc, folder) in procs.items()}


def _refused(result, *words):
    code, stdout, stderr, cpu, folder = result
    assert code == 2, (code, stdout, stderr)
    # The supervisor's heartbeat may show on a slow machine; the error is
    # the one other line.
    lines = [ln for ln in stderr.strip().splitlines()
             if not ln.startswith("[design] still ")]
    assert len(lines) == 1, stderr
    assert "Traceback" not in stderr
    assert lines[0].startswith("drake-sparse design: error: ")
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert cpu < _QUICK_CPU, cpu
    assert not (folder / "out.json").exists()
    return lines[0]


def test_p40_multiplier_gets_past_reading_the_file(tmp_path):
    # Defect 9: it hung listing 2**40 vertices to print their count.
    save_lpv_model(_model(2, 40), tmp_path / "p40.json")
    proc = _start(["design", "--model-file", "p40.json", "--formulation",
                   "multiplier", "--max-iterations", "1", "--gamma0",
                   "0.98", "--no-polish", "-o", "out.json"], tmp_path)
    # The old code printed nothing more: a hang ends with the kill.
    guard = threading.Timer(_HANG, proc.kill)
    guard.start()
    line = ""
    try:
        for line in proc.stdout:
            if "model built" in line:
                break
        assert "model built" in line, line
        assert f"{2**40} vertices" in line
    finally:
        guard.cancel()
        # Past the file (the design itself is tested elsewhere): stop it
        # here, which removes the unfinished output.
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=_HANG)
    assert proc.returncode in (0, 130)
    assert proc.returncode == 0 or not (tmp_path / "out.json").exists()


def test_p40_vertices_refused_suggesting_multiplier(refusals):
    _refused(refusals["vertices40"], "--formulation", "multiplier",
                    "2**40")


def test_vertex_form_limit_in_the_library():
    m = _model(2, MAX_VERTEX_PARAMETERS + 1)
    assert resolve_formulation(m, "auto") == "multiplier"
    with pytest.raises(ValueError, match="formulation='multiplier'"):
        resolve_formulation(m, "vertices")
    assert resolve_formulation(_model(2, MAX_VERTEX_PARAMETERS),
                               "vertices") == "vertices"


def test_nx300_refused_with_the_estimate(refusals):
    _refused(refusals["nx300"], "estimated", "GiB", "limit",
                    "nx = 300")


def test_nx5000_refused_with_the_estimate(refusals):
    _refused(refusals["nx5000"], "estimated", "PiB", "nx = 5000")


def test_num_bars_500_refused_before_building(refusals):
    _refused(refusals["bars500"], "--num-bars", "64")
    code, stdout, *_ = refusals["bars500"]
    assert "building" not in stdout


def test_library_refuses_before_building(monkeypatch):
    # The check is in the synthesis (so the study and the sweep have it):
    # refused in well under the time the first dense stack would take.
    t0 = time.monotonic()
    with pytest.raises(ProgramTooLargeError, match="estimated .* GiB"):
        solve_sparse_lmi(_model(300, 0), norm="hinf", gamma0=1.0,
                         gamma_ub=100.0)
    with pytest.raises(ProgramTooLargeError, match="multiplier"):
        solve_sparse_lmi(_model(300, 2), norm="h2", gamma0=1.0,
                         gamma_ub=100.0, formulation="multiplier")
    assert time.monotonic() - t0 < 10
    # The limit is overridable, and a bad override is named.
    m = two_oscillators()
    monkeypatch.setenv(MEMORY_LIMIT_ENV, "1000")
    with pytest.raises(ProgramTooLargeError, match="above the limit of"):
        build_lmi_problem(m, norm="hinf", gamma0=1.0, gamma_ub=100.0)
    monkeypatch.setenv(MEMORY_LIMIT_ENV, "lots")
    with pytest.raises(ValueError, match=MEMORY_LIMIT_ENV):
        build_lmi_problem(m, norm="hinf", gamma0=1.0, gamma_ub=100.0)


@pytest.mark.parametrize("form, norm, nx, p, nz", [
    ("vertices", "hinf", 20, 0, None),
    ("vertices", "h2", 20, 2, None),
    ("vertices", "h2", 8, 0, 60),
    ("multiplier", "hinf", 24, 2, None),
    ("multiplier", "h2", 16, 3, None),
])
def test_estimate_matches_the_program(form, norm, nx, p, nz):
    """The counted sizes are the built program's, and the estimate is
    within a factor 3 of the measured peak of building it."""
    m = _model(nx, p, nu=3, nz=nz)
    sel = list(range(m.nu))
    if form == "vertices":
        n, blocks = vertex_program_size(m, norm=norm, gamma0=2.0,
                                        selected=sel, pw=p)
    else:
        n, blocks = multiplier_program_size(
            m, norm=norm, gamma0=2.0, selected=sel, scheduled=True,
            factors=parameter_factors(m))
    tracemalloc.start()
    try:
        prob = build_lmi_problem(m, norm=norm, gamma0=2.0, gamma_ub=100.0,
                                 formulation=form)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert prob.layout.n == n
    assert sorted(lmi.M.const.shape[0] for lmi in prob.lmis) == sorted(
        size for size, count in blocks for _ in range(count))
    est = estimate_program_bytes(n, blocks)
    assert peak / 3 < est < 3 * peak, (est, peak)
