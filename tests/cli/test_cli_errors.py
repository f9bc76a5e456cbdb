"""Bad input: one line naming the argument, before any work (issue 7,
items 5 and 6).

Before: ``design -o`` into a missing folder, ``/proc``, a folder and
``study -o FILE`` failed only after the whole run, with tracebacks; config
files missing, a folder, bad YAML or not UTF-8 and ``--set duration=[1,``
gave tracebacks; ``--sqrt-gamma-ub -14``, ``--max-angle`` with
``--model lti`` and duplicate list entries were accepted.
"""

import argparse
import math
import os

import pytest
from cli_runs import TINY, run_cli

from drake_sparse.cli import arguments as cli_inputs
from drake_sparse.cli import main as cli
from drake_sparse.cli.arguments import box_warning
from drake_sparse.cli.main import main


def one_line_error(capsys, argv, *needles):
    """Runs ``main(argv)``; checks exit 2, one stderr line, no work."""
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == 2, (out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"drake-sparse {argv[0]}: error: "), lines[0]
    for n in needles:
        assert n in lines[0], lines[0]
    # Before any work: not even the model build was announced.
    assert out == "", out
    return lines[0]


@pytest.fixture
def files(tmp_path):
    (tmp_path / "folder").mkdir()
    (tmp_path / "thesis.tex").write_text("mine\n")
    (tmp_path / "bad.yaml").write_text("duration: [1,\n")
    (tmp_path / "latin1.yaml").write_bytes(b"# caf\xe9\nduration: 5\n")
    return tmp_path


def test_design_output_paths(capsys, files):
    for output, why in [
        (f"{files}/missing/d.json", "does not exist"),
        ("/proc/x.json", "cannot write into /proc"),
        (f"{files}/folder", "is a folder"),
        (f"{files}/newdir/", "ends with a '/'"),
        (f"{files}/thesis.tex", "not written by drake-sparse"),
    ]:
        one_line_error(capsys, ["design", "-o", output], repr(output), why)
    assert (files / "thesis.tex").read_text() == "mine\n"


def test_design_replaces_only_a_design_file(files):
    # An earlier design file may be replaced (it is ours): the check says
    # yes to it and no to any other JSON.
    from drake_sparse.workflows.output import check_output_file

    design = files / "d.json"
    design.write_text('{"format": "drake_sparse.SparseDesign"}')
    assert cli_inputs.is_design_file(str(design))
    check_output_file(design, may_replace=cli_inputs.is_design_file)
    other = files / "o.json"
    other.write_text('{"format": "something else"}')
    assert not cli_inputs.is_design_file(str(other))


def test_study_output_and_config_errors(capsys, files):
    one_line_error(
        capsys, ["study", "-o", str(files / "thesis.tex"), *TINY],
        "not a folder",
    )
    out = str(files / "out")
    for config, why in [
        (files / "nope.yaml", "does not exist"),
        (files / "folder", "is a folder"),
        (files / "bad.yaml", "invalid YAML at line 2, column 1"),
        (files / "latin1.yaml", "not UTF-8 text (byte 0xe9 at offset 5)"),
    ]:
        one_line_error(
            capsys, ["study", "-o", out, "--config", str(config)],
            f"config file {str(config)!r}", why,
        )
    assert not os.path.exists(out)


@pytest.mark.parametrize(
    "override, why",
    [
        ("duration=[1,", "key 'duration': '[1,' is not a YAML value"),
        ("duration=abc", "key 'duration': could not convert"),
        ("duration=0.01", "duration must be >= 1 s"),
        ("wing.num_bars=x", "key 'wing.num_bars'"),
        ("norms=[hinf,hinf]", "norms lists an entry twice"),
        ("models=[lti,lti]", "models lists an entry twice"),
        ("sqrt_gamma_ub=[14,14.0]", "sqrt_gamma_ub lists an entry twice"),
        ("sqrt_gamma_ub=[-14]", "sqrt_gamma_ub must be"),
    ],
)
def test_study_bad_overrides(capsys, tmp_path, override, why):
    one_line_error(
        capsys, ["study", "-o", str(tmp_path / "out"), "--set", override],
        why,
    )


@pytest.mark.parametrize(
    "args, why",
    [
        (["--sqrt-gamma-ub", "-14"], "--sqrt-gamma-ub must be a finite "
                                     "number > 0, got -14"),
        (["--sqrt-gamma-ub", "0"], "--sqrt-gamma-ub must be"),
        (["--gamma-ub", "nan"], "--gamma-ub must be"),
        (["--gamma0", "-1"], "--gamma0 must be"),
        (["--model", "lti", "--max-angle", "0.3"],
         "--max-angle has no effect with --model lti"),
    ],
)
def test_design_bad_arguments(capsys, tmp_path, args, why):
    one_line_error(
        capsys, ["design", "-o", str(tmp_path / "d.json"), *args], why
    )


def test_argparse_errors_are_one_line(tmp_path):
    proc = run_cli(["design", "--norm", "h3"], cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.splitlines() == [
        "drake-sparse design: error: argument --norm: invalid choice: 'h3' "
        "(choose from 'hinf', 'h2') (see --help)"
    ]


def test_errors_through_the_supervisor(tmp_path):
    # The real command line (supervisor + worker) passes the code on.
    (tmp_path / "bad.yaml").write_text("duration: [1,\n")
    for args in (
        ["design", "-o", "/proc/x.json"],
        ["study", "--config", "bad.yaml", "-o", "out"],
    ):
        proc = run_cli(args, cwd=tmp_path)
        assert proc.returncode == 2, proc.stderr
        assert len(proc.stderr.splitlines()) == 1, proc.stderr
        assert "Traceback" not in proc.stderr
        assert proc.stdout == ""
    assert os.listdir(tmp_path) == ["bad.yaml"]


def test_box_warning():
    # The threshold pi/2 (a bar perpendicular to its neighbour).
    assert box_warning(0.5, "--max-angle") is None
    assert box_warning(math.pi / 2, "--max-angle") is None
    text = box_warning(10.0, "--max-angle")
    assert text.startswith("--max-angle 10 rad exceeds pi/2")
    assert "|q|^2" in text


def test_box_warning_is_shown_before_work(capsys, tmp_path):
    code = main(["design", "--max-angle", "10", "-o",
                 str(tmp_path / "missing" / "d.json")])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    warning, error = err.strip().splitlines()
    assert warning.startswith("drake-sparse design: warning: --max-angle 10")
    assert "does not exist" in error


def test_unexpected_errors_keep_their_traceback(capsys):
    # A RuntimeError not raised by drake_sparse is a bug: not a one-liner.
    def bug(args):
        raise RuntimeError("a bug")

    with pytest.raises(RuntimeError, match="a bug"):
        cli.run_command(argparse.Namespace(func=bug, command="design"))
    # drake_sparse's own error classes are documented: one line.
    from drake_sparse.common.errors import SolverFailureError

    def failure(args):
        raise SolverFailureError("clarabel: NumericalError", status="x")

    code = cli.run_command(argparse.Namespace(func=failure, command="design"))
    assert code == 2
    assert capsys.readouterr().err == (
        "drake-sparse design: error: clarabel: NumericalError\n"
    )


def test_heartbeat_names_the_step_after_each_progress_line():
    # What the supervisor's heartbeat says while the next step runs.
    for line, doing in [
        ("hinf_lti_ub14: designing", "solving the first reweighting SDP"),
        ("building the LPV wing model", "building the model"),
        ("LPV model built in 0.2 s: nx=10", "solving the first reweighting"
                                           " SDP"),
        ("[reweight  3] active [0, 2]", "solving the next reweighting SDP"),
        ("[prune] converged; keeping [0]", "solving the final SDP on the "
                                           "kept actuators"),
        ("x: [final] actuators [0, 2]", "certifying the design"),
        ("open loop: simulating", "simulating"),
        # A study line names the stage itself (study_tasks.study_stage).
        ("h2_lti_ub14: simulated; now designing 2 of 4 (1 of 5 "
         "simulations done)", "designing 2 of 4 (1 of 5 simulations done)"),
        ("[greedy] dropped 3", "running the greedy elimination"),
        ("[greedy] dropped 3 (gamma_3 = 0.1); now [0, 1]",
         "running the greedy elimination"),
        ("something else", "working"),
    ]:
        assert cli.next_step(line) == doing, line
