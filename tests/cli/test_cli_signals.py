"""Interrupted runs: SIGINT/SIGTERM remove the unfinished output (issue 7,
item 2), and a long solve is never silent (item 7).

Real subprocess runs of the command line (supervisor + worker). Before the
supervisor, SIGTERM left a hidden half-written ``.study-XXXX/`` and SIGINT
printed a traceback; a solve inside Drake's C++ held the interpreter lock,
so neither a signal handler nor a heartbeat thread could run until it
returned.
"""

import os
import shutil
import signal
import time

import pytest
from cli_runs import TINY, Child, descendants, run_cli

from drake_sparse.common import interrupt


def tree_bytes(folder):
    return {
        p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()
    }


@pytest.fixture(scope="module")
def earlier_output(tmp_path_factory):
    """One finished tiny study (copied by each test)."""
    base = tmp_path_factory.mktemp("earlier")
    proc = run_cli(["study", "-o", "out", *TINY], cwd=base)
    assert proc.returncode == 0, proc.stderr
    return base / "out"


@pytest.mark.parametrize(
    "sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)]
)
def test_interrupted_study_leaves_earlier_output(
    tmp_path, earlier_output, sig, code
):
    shutil.copytree(earlier_output, tmp_path / "out")
    before = tree_bytes(tmp_path / "out")
    # A long simulation, so the run is surely still going at the signal.
    args = ["study", "-o", "out", "--overwrite", *TINY,
            "--set", "duration=3600"]
    child = Child(args, cwd=tmp_path)
    child.wait_for(
        lambda: any(n.startswith(".out.tmp-") for n in os.listdir(tmp_path)),
        "temporary folder",
    )
    child.proc.send_signal(sig)
    assert child.finish() == code
    # Beside the progress bar (tqdm's "study: designs:   0%|..." and the
    # blank left by its carriage return), one line: the interruption.
    lines = [e for e in child.err if e.strip() and "%|" not in e]
    assert lines == [
        f"drake-sparse study: interrupted by {sig.name}; the unfinished "
        "output was removed, earlier outputs are untouched"
    ]
    assert sorted(os.listdir(tmp_path)) == ["out"]  # nothing hidden left
    assert tree_bytes(tmp_path / "out") == before


def test_design_interrupted_in_a_solve_writes_nothing(tmp_path):
    # The default LPV design: SIGINT right after the model build lands in
    # the first SDP solve (C++), so the worker is killed after GRACE.
    child = Child(["design", "-o", "d.json"], cwd=tmp_path)
    child.wait_for(
        lambda: any("model built" in line for line in child.out),
        "model built line",
    )
    child.proc.send_signal(signal.SIGINT)
    assert child.finish() == 130
    lines = [e for e in child.err if " still " not in e]
    assert lines == [
        "drake-sparse design: interrupted by SIGINT; the unfinished output "
        "was removed, earlier outputs are untouched"
    ]
    assert os.listdir(tmp_path) == []


def test_heartbeat_during_a_long_solve(tmp_path):
    child = Child(
        ["design", "-o", "d.json"], cwd=tmp_path,
        env={"DRAKE_SPARSE_HEARTBEAT": "0.5"},
    )
    child.wait_for(
        lambda: any("still solving" in line for line in child.err),
        "heartbeat line",
    )
    child.proc.send_signal(signal.SIGTERM)
    assert child.finish() == 143
    beats = [e for e in child.err if " still " in e]
    assert beats[0].startswith(
        "[design] still solving the first reweighting SDP ("
    )
    assert beats[0].endswith(" s)")
    assert child.err[-1].startswith("drake-sparse design: interrupted by "
                                    "SIGTERM")
    # The build step is announced before and after, with its time.
    assert child.out[0] == "[design] building the LPV wing model (5 bars) ..."
    assert child.out[1].startswith("[design] model built in ")
    assert os.listdir(tmp_path) == []


def test_deferred_signals_hold_the_interrupt(monkeypatch):
    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    monkeypatch.setattr(
        interrupt, "_state", dict(first=None, pending=None, defer=0)
    )
    try:
        interrupt.install_worker_handlers()
        reached = False
        with pytest.raises(interrupt.Interrupted) as info:
            with interrupt.deferred_signals():
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(0.01)  # the handler runs here, and defers
                reached = True
        assert reached
        assert info.value.exit_code == 143
        # A second signal while unwinding is ignored.
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.01)
    finally:
        for s, h in old.items():
            signal.signal(s, h)




@pytest.mark.skipif(not os.path.isdir("/proc"), reason="needs /proc")
def test_interrupted_parallel_study_leaves_no_process(tmp_path):
    # Two designs and three simulations on a pool of two processes (the
    # study's executor); the signal lands during the simulations. Before,
    # the worker was killed while waiting for them and the pool's
    # processes were left running after the command had exited.
    args = ["study", "-o", "out", *TINY, "--set", "norms=[hinf,h2]",
            "--set", "duration=3600", "--workers", "2"]
    child = Child(args, cwd=tmp_path)
    # Both designs done: the pool now runs the (long) simulations.
    child.wait_for(
        lambda: sum("reweighted" in line for line in child.out) == 2,
        "both designs",
    )
    time.sleep(1.0)
    procs = descendants(child.proc.pid)
    assert len(procs) >= 3  # the worker, the forkserver, the pool
    child.proc.send_signal(signal.SIGTERM)
    assert child.finish() == 143
    deadline = time.monotonic() + 10
    while procs & descendants(1) and time.monotonic() < deadline:
        time.sleep(0.1)
    alive = [p for p in procs if os.path.exists(f"/proc/{p}")
             and open(f"/proc/{p}/stat").read().rsplit(")", 1)[1].split()[0]
             != "Z"]
    assert alive == []
    assert os.listdir(tmp_path) == []
