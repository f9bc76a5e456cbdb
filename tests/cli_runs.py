"""Running this checkout's command line in subprocesses, for the tests.

Shared by the tests of every layer that check the CLI as a user runs it.
"""

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

# The checkout whose package the subprocesses import (this file is
# <checkout>/tests/cli_runs.py).
ROOT = str(Path(__file__).resolve().parents[1])


# A study of about two seconds: one norm, the LTI model only, a 2-bar wing,
# two reweighting iterations, a 1 s simulation, no replays.
TINY = [
    "--set", "norms=[hinf]",
    "--set", "models=[lti]",
    "--set", "sqrt_gamma_ub=[14]",
    "--set", "wing.num_bars=2",
    "--set", "reweighting.max_iterations=2",
    "--set", "certificate_samples=0",
    "--set", "duration=1",
    "--set", "replays=false",
]


def run_cli(args, cwd, env=None, **kwargs):
    """Runs this checkout's CLI in ``cwd``; returns the CompletedProcess."""
    full_env = dict(os.environ, PYTHONPATH=ROOT, **(env or {}))
    return subprocess.run(
        [sys.executable, "-m", "drake_sparse.cli", *args],
        cwd=cwd,
        env=full_env,
        capture_output=True,
        text=True,
        timeout=120,
        **kwargs,
    )


# The wait for a state of the child (a temporary folder, a line) [s].
WAIT = 90


class Child:
    """A CLI subprocess whose stdout and stderr lines are collected."""

    def __init__(self, args, cwd, env=None):
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "drake_sparse.cli", *args],
            cwd=cwd,
            env=dict(os.environ, PYTHONPATH=ROOT, **(env or {})),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.out, self.err = [], []
        self._readers = [
            threading.Thread(target=self._read, args=(s, lines), daemon=True)
            for s, lines in ((self.proc.stdout, self.out),
                             (self.proc.stderr, self.err))
        ]
        for t in self._readers:
            t.start()

    @staticmethod
    def _read(stream, lines):
        for line in stream:
            lines.append(line.rstrip("\n"))

    def wait_for(self, condition, what):
        deadline = time.monotonic() + WAIT
        while not condition():
            if self.proc.poll() is not None:
                pytest.fail(f"ended ({self.proc.returncode}) before {what}: "
                            f"{self.out} {self.err}")
            if time.monotonic() > deadline:
                self.proc.kill()
                pytest.fail(f"no {what} within {WAIT} s")
            time.sleep(0.05)

    def finish(self):
        try:
            code = self.proc.wait(timeout=WAIT)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            pytest.fail("did not end after the signal")
        for t in self._readers:
            # A process left behind would hold the pipes open.
            t.join(timeout=WAIT)
            assert not t.is_alive(), "a child process still holds the pipes"
        return code


def descendants(pid):
    """Live (non-zombie) processes below ``pid``, from /proc."""
    parents = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    stat = f.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if stat[0] != "Z":
                parents[int(entry)] = int(stat[1])
    found, todo = set(), [pid]
    while todo:
        p = todo.pop()
        kids = [c for c, pp in parents.items() if pp == p]
        found.update(kids)
        todo += kids
    return found
