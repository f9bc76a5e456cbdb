"""Hardening, second round (issue 15): the sweep's output folder, its
resumed state and the output checks (defects 1, 2, 11, 20, 29, 31, 32, 34).

Command-line defects are tested with real subprocess runs of this
checkout's CLI: exit code 2, one line on stderr naming the argument or
file, no traceback, nothing written. The refusals are started together
(one module fixture) so that their start-up times overlap. The sweeps are
tiny: the 2-bar LTI wing, H2 at sqrt(gamma_UB) = 14, no exact search, no
certificate samples, 0.1 s simulations.
"""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from cli_runs import TINY

import drake_sparse
import drake_sparse.workflows.sweep as sweep
from drake_sparse.workflows.output import (
    TEMP_NAME_EXTRA,
    check_output_dir,
    check_output_file,
)
from drake_sparse.workflows.sweep import LOCK, MARKER, run_sweep
from drake_sparse.workflows.sweep_config import (
    MAX_SWEEP_POINTS,
    SweepConfig,
    parse_values,
)

# The checkout whose package this test imports: the subprocesses run it.
ROOT = str(Path(drake_sparse.__file__).resolve().parents[1])

# The wait for a CLI run [s] (machines are shared and noisy).
WAIT = 240

# The CLI arguments of a tiny sweep (without --gamma0 and --output).
_ARGS = ["sweep", "--model", "lti", "--norm", "h2", "--sqrt-gamma-ub", "14",
         "--num-bars", "2", "--no-exact", "--duration", "0.1",
         "--workers", "1"]

_LONG = "d" * 245 + ".json"  # 250 bytes: fits NAME_MAX, its temp does not


def _tiny(**kw):
    base = dict(models=["lti"], norms=["h2"], gamma0=[0.3],
                sqrt_gamma_ub=[14.0], num_bars=2, exact=False, duration=0.1,
                certificate_samples=0)
    return SweepConfig(**{**base, **kw})


def _start(args, cwd):
    return subprocess.Popen(
        [sys.executable, "-m", "drake_sparse.cli", *args], cwd=cwd,
        env=dict(os.environ, PYTHONPATH=ROOT), stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, start_new_session=True)


def _finish(proc, timeout=WAIT):
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        return None, "", f"still running after {timeout} s (killed)"
    return proc.returncode, out, err


def _refused(result, *words):
    """Asserts a one-line refusal (exit 2) that contains ``words``."""
    code, _, err = result
    assert code == 2, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


def _snapshot(folder):
    return {p.name: p.read_bytes() for p in sorted(Path(folder).iterdir())}


def _immutable(path):
    """Sets the immutable attribute on ``path``; False where it cannot."""
    try:
        r = subprocess.run(["chattr", "+i", str(path)], capture_output=True)
    except OSError:
        return False
    return r.returncode == 0


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A finished tiny sweep (gamma0 0.3), made in this process."""
    out = tmp_path_factory.mktemp("finished") / "S"
    run_sweep(_tiny(), output_dir=out, progress=None)
    return out


@pytest.fixture
def earlier(finished, tmp_path):
    """A copy of :func:`finished` to resume."""
    out = tmp_path / "S"
    shutil.copytree(finished, out)
    return out


@pytest.fixture(scope="module")
def refusals(tmp_path_factory, finished):
    """The CLI refusals, started together; ``{case: (code, out, err)}``
    and the folders they were given."""
    base = tmp_path_factory.mktemp("cli")
    truncated = base / "truncated"
    shutil.copytree(finished, truncated)
    text = (truncated / "sweep.json").read_text()
    (truncated / "sweep.json").write_text(text[: len(text) // 2])
    frozen = base / "frozen"
    frozen.mkdir()
    can_freeze = _immutable(frozen)
    cases = {
        "solver": [*_ARGS, "--gamma0", "0.3", "--solver", "nope", "-o",
                   "bad_solver"],
        "seed": [*_ARGS, "--gamma0", "0.3", "--seed", "-1", "-o",
                 "bad_seed"],
        "truncated": [*_ARGS, "--gamma0", "0.3", "-o", "truncated"],
        "long_name": ["design", "--num-bars", "2", "--max-iterations", "1",
                      "--no-polish", "-o", _LONG],
    }
    try:
        parse_values(f"0.1:0.5:{MAX_SWEEP_POINTS + 1}", "--gamma0")
    except ValueError:
        # (Started only where the library refuses a count beyond the
        # limit: otherwise the run would try to allocate 8 GB.)
        cases["huge"] = [*_ARGS, "--gamma0", "0.1:0.5:1000000000", "-o",
                         "huge"]
    if can_freeze:
        cases["frozen_sweep"] = [*_ARGS, "--gamma0", "0.3", "-o", "frozen"]
        cases["frozen_study"] = ["study", *TINY, "-o", "frozen"]
    try:
        procs = {k: _start(a, base) for k, a in cases.items()}
        results = {k: _finish(p) for k, p in procs.items()}
    finally:
        if can_freeze:
            subprocess.run(["chattr", "-i", str(frozen)])
    return base, results, can_freeze


# 1. Two runs on one folder at once.

def test_a_folder_in_use_is_refused_with_the_holders_pid(tmp_path):
    # A long first run (30 points); the second starts once the first has
    # written its state, is refused, then the first is interrupted.
    first = _start([*_ARGS, "--gamma0", "0.1:0.5:30", "-o", "S"], tmp_path)
    out = tmp_path / "S"
    try:
        deadline = time.monotonic() + WAIT
        while not (out / "sweep.json").exists():
            assert first.poll() is None, first.communicate()
            assert time.monotonic() < deadline, "the first run never began"
            time.sleep(0.05)
        lock_pid = (out / LOCK).read_text().strip()
        second = _finish(_start([*_ARGS, "--gamma0", "0.45", "-o", "S"],
                                tmp_path))
        line = _refused(second, "'S'", "is in use by another drake-sparse "
                        f"run (pid {lock_pid})")
        assert first.poll() is None, "the first run ended too soon"
    finally:
        if first.poll() is None:
            first.send_signal(signal.SIGINT)
        code, _, err = _finish(first)
    assert code == 130, err
    assert "Traceback" not in line
    # The interrupted first run's folder: its points only, every file on
    # disk its own and listed, no lock or temporary file left.
    marker = json.loads((out / MARKER).read_text())
    state = json.loads((out / "sweep.json").read_text())
    assert state["points"] and all(
        "_g0p45" not in k for k in state["points"])
    names = set(os.listdir(out)) - {MARKER}
    assert names <= set(marker["files"]), names - set(marker["files"])
    assert not [n for n in names if n.startswith(".")]


def test_the_lock_is_released_and_a_stale_one_taken_over(earlier):
    (earlier / LOCK).write_text("999999\n")  # left by a killed run
    again = run_sweep(_tiny(), output_dir=earlier, progress=None)
    assert (again["computed"], again["reused"]) == (0, 1)
    assert not (earlier / LOCK).exists()


# 2. A resumed sweep and a file it did not write.

def test_a_file_the_sweep_did_not_write_is_never_overwritten(
        earlier, tmp_path, monkeypatch):
    mine = earlier / "design_lti_h2_ub14_g0p4.json"
    mine.write_text("my own notes\n")
    # A marker that claims a file outside the folder: ignored.
    victim = tmp_path / "victim.txt"
    victim.write_text("keep\n")
    marker = json.loads((earlier / MARKER).read_text())
    marker["files"].append("../victim.txt")
    (earlier / MARKER).write_text(json.dumps(marker))
    before = _snapshot(earlier)
    real = sweep.point_task

    def no_work(task):
        raise AssertionError("work started")

    monkeypatch.setattr(sweep, "point_task", no_work)
    with pytest.raises(ValueError, match=r"design_lti_h2_ub14_g0p4\.json is "
                       r"in the way.*never overwritten"):
        run_sweep(_tiny(gamma0=[0.3, 0.4]), output_dir=earlier,
                  progress=None)
    assert _snapshot(earlier) == before
    # Moved away, the run resumes: the finished point is reused.
    mine.rename(tmp_path / "notes.json")
    monkeypatch.setattr(sweep, "point_task", real)
    again = run_sweep(_tiny(gamma0=[0.3, 0.4]), output_dir=earlier,
                      progress=None)
    assert (again["computed"], again["reused"]) == (1, 1)
    assert victim.read_text() == "keep\n"
    assert (tmp_path / "notes.json").read_text() == "my own notes\n"
    marker = json.loads((earlier / MARKER).read_text())
    assert "design_lti_h2_ub14_g0p4.json" in marker["files"]
    assert "../victim.txt" not in marker["files"]


# 11. A grid too large to run.

def test_a_grid_beyond_the_limit_is_refused_before_it_is_made(refusals):
    assert MAX_SWEEP_POINTS == 10_000
    assert len(parse_values("0.1:0.5:10000", "--gamma0")) == 10_000
    with pytest.raises(ValueError, match=r"--gamma0 asks for 10,001 values, "
                       r"more than the 10,000"):
        parse_values("0.1:0.5:10001", "--gamma0")
    with pytest.raises(ValueError, match="10,002 points"):
        _tiny(norms=["h2", "hinf"],
              gamma0=[0.1 + i * 1e-4 for i in range(5001)]).validate()
    base, results, _ = refusals
    _refused(results["huge"], "--gamma0", "1,000,000,000 values")
    assert not (base / "huge").exists()


# 20. and 34. An edited or truncated sweep.json on resume.

@pytest.mark.parametrize("edit, what", [
    (lambda s: [], r"top level: a JSON list"),
    (lambda s: {**s, "points": []}, r"'points': missing or not an object"),
    (lambda s: {**s, "points": {k: {x: y for x, y in r.items()
                                    if x != "status"}
                                for k, r in s["points"].items()}},
     r"points\['lti_h2_ub14_g0p3'\]: no key 'status'"),
    (lambda s: {**s, "points": {k: {**r, "actuators": [7]}
                                for k, r in s["points"].items()}},
     r"points\['lti_h2_ub14_g0p3'\]\['actuators'\]: not a list of "
     r"actuator indices 0..1"),
])
def test_an_edited_state_is_refused_naming_the_file_and_key(
        earlier, edit, what):
    path = earlier / "sweep.json"
    path.write_text(json.dumps(edit(json.loads(path.read_text()))))
    before = _snapshot(earlier)
    with pytest.raises(ValueError, match=rf"sweep results .*S/sweep\.json: "
                       rf"{what}"):
        run_sweep(_tiny(), output_dir=earlier, progress=None)
    assert _snapshot(earlier) == before


def test_a_truncated_state_is_refused_naming_the_file(earlier, refusals):
    path = earlier / "sweep.json"
    path.write_text(path.read_text()[:100])
    with pytest.raises(ValueError, match=r"sweep results .*S/sweep\.json: "
                       r"not valid JSON \("):
        run_sweep(_tiny(), output_dir=earlier, progress=None)
    base, results, _ = refusals
    before = _snapshot(base / "truncated")
    _refused(results["truncated"], "truncated/sweep.json",
             "not valid JSON")
    assert _snapshot(base / "truncated") == before


# 29. Bad settings create nothing.

def test_bad_settings_are_refused_before_the_folder_is_made(
        tmp_path, refusals):
    for bad, match in ((dict(solver="nope"), "solver must be one of"),
                       (dict(seed=-1), "seed must be an integer from 0"),
                       (dict(seed=2**32), "seed must be an integer from 0"),
                       (dict(certificate_samples=-2), "certificate_samples"),
                       (dict(exact="yes"), "exact must be True or False")):
        with pytest.raises(ValueError, match=match):
            run_sweep(_tiny(**bad), output_dir=tmp_path / "S",
                      progress=None)
        assert not (tmp_path / "S").exists()
    base, results, _ = refusals
    _refused(results["solver"], "--solver", "'nope'")
    _refused(results["seed"], "--seed", "-1")
    assert not (base / "bad_solver").exists()
    assert not (base / "bad_seed").exists()


# 31. An output folder that cannot be written.

def test_a_folder_that_cannot_be_written_is_refused_before_the_work(
        tmp_path, refusals):
    base, results, can_freeze = refusals
    if not can_freeze:
        pytest.skip("chattr +i is not available here")
    for case in ("frozen_sweep", "frozen_study"):
        _refused(results[case], "--output 'frozen'", "cannot write into",
                 "Operation not permitted")
    assert os.listdir(base / "frozen") == []
    frozen = tmp_path / "frozen"
    frozen.mkdir()
    assert _immutable(frozen)
    try:
        with pytest.raises(ValueError, match="cannot write into"):
            check_output_dir(frozen, "--output")
    finally:
        subprocess.run(["chattr", "-i", str(frozen)])


# 32. An output name too long for its temporary name.

def test_a_name_too_long_for_its_temporary_name_is_refused(
        tmp_path, refusals):
    limit = os.pathconf(tmp_path, "PC_NAME_MAX")
    assert len(_LONG) <= limit < len(_LONG) + TEMP_NAME_EXTRA
    with pytest.raises(ValueError, match=rf"--output .*the name is 250 "
                       rf"bytes.*limit of {limit} bytes"):
        check_output_file(tmp_path / _LONG, "--output")
    ok = "d" * (limit - TEMP_NAME_EXTRA - 5) + ".json"
    assert check_output_file(tmp_path / ok, "--output").endswith(ok)
    base, results, _ = refusals
    _refused(results["long_name"], "--output", "the name is 250 bytes")
    assert not (base / _LONG).exists()
