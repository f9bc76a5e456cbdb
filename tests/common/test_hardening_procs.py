"""Issue 15, second hardening round: processes and the Dask connection.

- 8: ``kill -9`` of the supervisor (the ``drake-sparse`` process) of a
  parallel study used to leave its worker, the fork server and the pool
  running to the end, which then published the study; now every process
  dies with its parent and nothing is published.
- 12: ``--scheduler`` is checked (``tcp://HOST:PORT`` and the like) before
  anything; an unreachable scheduler is a one-line error after a bounded
  wait, with nothing written.
- 13: a scheduler without workers is a one-line error after a bounded,
  stated wait (with a warning when the wait starts), not a silent hang.

Real subprocess runs of the command line (Dask on 127.0.0.1 only).
"""

import os
import signal
import subprocess
import sys
import time

import pytest
from cli_runs import ROOT, TINY, Child, descendants

from drake_sparse.common import executor

_SWEEP = ["sweep", "-o", "out", "--num-bars", "2", "--norm", "hinf",
          "--sqrt-gamma-ub", "14", "--gamma0", "0.2", "--no-exact",
          "--duration", "1"]


def _cli(args, cwd, env=None, timeout=120):
    """The console-script path (main() with the real sys.argv)."""
    t0 = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "drake_sparse.cli", *args], cwd=cwd,
        env=dict(os.environ, PYTHONPATH=ROOT, **(env or {})),
        capture_output=True, text=True, timeout=timeout,
    )
    return proc, time.monotonic() - t0


def _one_line_error(proc, *words):
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    for word in words:
        assert word in lines[0], lines[0]
    return lines[0]


def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


# -- 8: kill -9 of the supervisor ------------------------------------------

@pytest.mark.skipif(not sys.platform.startswith("linux"),
                    reason="PR_SET_PDEATHSIG is Linux only")
def test_kill_9_of_the_supervisor_ends_every_process(tmp_path):
    # Long simulations: the pool is surely busy at the kill.
    args = ["study", "-o", "out", *TINY, "--set", "duration=1000",
            "--workers", "2"]
    child = Child(args, cwd=tmp_path)
    procs = set()
    try:
        # The worker, the resource tracker, the fork server, two pool
        # processes.
        child.wait_for(
            lambda: len(descendants(child.proc.pid)) >= 5,
            "the pool's processes",
        )
        procs = descendants(child.proc.pid)
        child.proc.kill()  # SIGKILL: the supervisor can do nothing
        child.proc.wait(timeout=10)
        deadline = time.monotonic() + 10
        while any(_alive(p) for p in procs) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert [p for p in procs if _alive(p)] == []
        # Nothing published later, no hidden temporary folder left (the
        # worker removed it on its way out).
        time.sleep(1.0)
        assert os.listdir(tmp_path) == []
    finally:
        for p in procs:  # (on failure: no orphan left to run for minutes)
            if _alive(p):
                os.kill(p, signal.SIGKILL)


def test_nothing_is_published_once_the_supervisor_is_gone():
    from drake_sparse.common import interrupt

    # The supervisor's pid reaches the child, which checks it.
    assert interrupt.SUPERVISOR_ENV == "DRAKE_SPARSE_SUPERVISOR_PID"
    env = dict(os.environ, PYTHONPATH=ROOT)
    env[interrupt.SUPERVISOR_ENV] = str(os.getpid())
    # A child whose supervisor is not its parent: gone, so it refuses to
    # publish (deferred_signals raises Interrupted at once).
    code = (
        "import os; from drake_sparse.common import interrupt as i\n"
        "assert i.supervisor_gone()\n"
        "try:\n"
        "    with i.deferred_signals():\n"
        "        print('published')\n"
        "except i.Interrupted as e:\n"
        "    print('refused', e.exit_code)\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], env=dict(
            env, **{interrupt.SUPERVISOR_ENV: str(os.getpid() + 10**6)}),
        capture_output=True, text=True, timeout=60,
    )
    assert proc.stdout.strip() == "refused 143", proc.stderr
    # Its real parent: not gone, the block runs.
    code = (
        "from drake_sparse.common import interrupt as i\n"
        "assert not i.supervisor_gone()\n"
        "with i.deferred_signals():\n"
        "    print('published')\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], env=env,
                          capture_output=True, text=True, timeout=60)
    assert proc.stdout.strip() == "published", proc.stderr


# -- 12: the scheduler's address -------------------------------------------

@pytest.mark.parametrize("address", [
    "garbage", "http://127.0.0.1:8786", "tcp://127.0.0.1:99999",
])
def test_bad_scheduler_address_is_refused_at_once(tmp_path, address):
    proc, took = _cli([*_SWEEP, "--scheduler", address], cwd=tmp_path)
    _one_line_error(proc, "--scheduler", repr(address), "tcp://HOST:PORT")
    assert took < 30  # no connection attempt, no 60 s hang at exit
    assert os.listdir(tmp_path) == []


def test_bad_scheduler_address_in_the_api():
    for bad in ("garbage", "http://h:1", "tcp://h:0", "tcp://h:x",
                "tcp://127.0.0.1", "tcp://:8786", "inproc://127.0.0.1/1/2",
                "tcp://h:8786/x", 8786):
        with pytest.raises(ValueError, match="scheduler must be"):
            executor.make_executor(scheduler=bad)
    with pytest.raises(ValueError, match="scheduler must be"):
        executor.check_scheduler_address(None)
    for good in ("tcp://127.0.0.1:8786", "tls://node-3.lab:8786",
                 "tcp://[::1]:8786", "ws://a.b:80"):
        assert executor.check_scheduler_address(good) == good


@pytest.mark.parametrize("command", ["sweep", "study"])
def test_unreachable_scheduler_fails_in_bounded_time(tmp_path, command):
    args = _SWEEP if command == "sweep" else ["study", "-o", "out", *TINY]
    proc, took = _cli(
        [*args, "--scheduler", "tcp://127.0.0.1:1"], cwd=tmp_path,
        env={"DRAKE_SPARSE_CONNECT_TIMEOUT": "1"},
    )
    _one_line_error(proc, "--scheduler", "tcp://127.0.0.1:1",
                    "within 1 s")
    assert took < 40
    assert os.listdir(tmp_path) == []  # no sweep folder, no study folder


def test_help_states_the_timeouts():
    proc = subprocess.run(
        [sys.executable, "-m", "drake_sparse.cli", "sweep", "--help"],
        env=dict(os.environ, PYTHONPATH=ROOT), capture_output=True,
        text=True, timeout=60,
    )
    text = " ".join(proc.stdout.split())
    assert f"{executor.CONNECT_TIMEOUT:g} s" in text
    assert f"{executor.WORKER_WAIT:g} s" in text
    assert "DRAKE_SPARSE_WORKER_WAIT" in text
    assert executor.CONNECT_TIMEOUT == 10.0
    assert executor.WORKER_WAIT == 60.0


# -- 13: a scheduler without workers ---------------------------------------

@pytest.fixture(scope="module")
def empty_scheduler():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=0, processes=True, host="127.0.0.1",
        dashboard_address=None,
    ) as cluster:
        yield cluster.scheduler_address


def test_scheduler_without_workers_gives_up(tmp_path, empty_scheduler):
    proc, took = _cli(
        [*_SWEEP, "--scheduler", empty_scheduler], cwd=tmp_path,
        env={"DRAKE_SPARSE_WORKER_WAIT": "1"},
    )
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    # The warning when the wait starts, then the error.
    assert len(lines) == 2, proc.stderr
    assert lines[0].startswith("no Dask worker is connected to "
                               f"{empty_scheduler}; waiting up to 1 s")
    assert lines[1].startswith("drake-sparse sweep: error: --scheduler "
                               f"{empty_scheduler}: no Dask worker")
    assert "within 1 s" in lines[1]
    assert "DRAKE_SPARSE_WORKER_WAIT" in lines[1]
    assert took < 40
    assert os.listdir(tmp_path) == []


def test_worker_wait_in_the_api(empty_scheduler, caplog):
    t0 = time.monotonic()
    with pytest.raises(OSError, match="no Dask worker .* within 0.5 s"):
        executor.make_executor(scheduler=empty_scheduler, worker_wait=0.5)
    assert time.monotonic() - t0 < 15
    assert "no Dask worker is connected" in caplog.text
    for bad in (0, -1, float("nan"), "5"):
        with pytest.raises(ValueError, match="worker_wait must be"):
            executor.make_executor(scheduler=empty_scheduler,
                                   worker_wait=bad)
