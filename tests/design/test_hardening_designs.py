"""Design files from a hostile probe (issue 15, second hardening round):
defects 5, 10 (verify), 15 and 16 (design files), 25, and a fuzz test.

Every bad design file must give one line naming the file and the key (a
:class:`DesignFileError` in-process, exit 2 from ``drake-sparse verify``),
never a traceback, a hang or a ``PASSED`` for a specification the
certificate did not check.
"""

import copy
import json
import os
import random
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import two_oscillators

from drake_sparse.certify.certify import certify_design
from drake_sparse.common.errors import DesignFileError
from drake_sparse.design.sparse_design import SparseDesign
from drake_sparse.lmi.synthesis import solve_sparse_lmi

_ROOT = str(Path(__file__).resolve().parents[2])
# A verify subprocess (imports numpy and drake_sparse; no solve) [s].
_TIMEOUT = 120


def _verify_all(*runs, cwd):
    """``drake-sparse verify ARGS`` of this checkout for each ARGS in
    ``runs``, as subprocesses run side by side (each is mostly imports);
    their CompletedProcess in order."""
    procs = [subprocess.Popen(
        [sys.executable, "-m", "drake_sparse.cli", "verify", *args],
        cwd=cwd, env=dict(os.environ, PYTHONPATH=_ROOT),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    ) for args in runs]
    done = []
    try:
        for args, proc in zip(runs, procs, strict=True):
            out, err = proc.communicate(timeout=_TIMEOUT)
            done.append(subprocess.CompletedProcess(
                args, proc.returncode, out, err))
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    return done


def _verify(*args, cwd):
    """``drake-sparse verify ARGS`` of this checkout, as a subprocess."""
    return _verify_all(args, cwd=cwd)[0]


def _one_line_error(proc, *needles):
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def design_dict():
    """A certified H-infinity design of two_oscillators, as its file's
    dict (about a second: one SDP, 2 vertices + 4 samples certified)."""
    model = two_oscillators()
    sol = solve_sparse_lmi(model, norm="hinf", gamma0=2.0, gamma_ub=5.0,
                           actuators=[0, 1], scheduled=True)
    cert = certify_design(model, norm="hinf", gamma0=2.0, X=sol.X, W=sol.W,
                          gammas=sol.gammas, Z=sol.Z,
                          actuators=sol.actuators, num_samples=4,
                          gamma_ub=5.0, solver_status=sol.status)
    assert cert.passed, cert.failures
    design = SparseDesign(
        norm="hinf", gamma0=2.0, gamma_ub=5.0, actuators=sol.actuators,
        gammas=sol.gammas, X=sol.X, W=sol.W, Z=sol.Z, model=model,
        scheduled=True, solver_stats={"solver": sol.solver},
        certificate=cert,
    )
    return json.loads(json.dumps(design.to_dict()))


def _write(tmp_path, d, name="d.json"):
    path = tmp_path / name
    path.write_text(json.dumps(d))
    return path


def _load_error(path, **kwargs):
    """The one-line DesignFileError of SparseDesign.load(path)."""
    with pytest.raises(DesignFileError) as info:
        SparseDesign.load(path, **kwargs)
    msg = str(info.value)
    assert "\n" not in msg, msg
    assert msg.startswith(f"design file {path}: "), msg
    return msg


def _check(d, prefix):
    return next(c for c in d["certificate"]["checks"]
                if c["name"].startswith(prefix))


def test_the_valid_design_loads(design_dict, tmp_path):
    design = SparseDesign.load(_write(tmp_path, design_dict))
    assert design.certificate.passed


# ----------------------------------- 5: a specification edited afterwards --


def test_verify_refuses_gamma0_edited_with_its_certificate(design_dict,
                                                          tmp_path):
    # gamma0 and certificate.gamma0 both lowered below the worst norm the
    # certificate measured (1.96 < 2.0): the keys agree with each other,
    # not with the check the certificate recorded (threshold 2.0).
    d = copy.deepcopy(design_dict)
    worst = d["certificate"]["margins"]["performance_norm"]
    assert 1.9 < worst < 2.0
    d["gamma0"] = d["certificate"]["gamma0"] = 0.5
    path = _write(tmp_path, d)
    line = _one_line_error(_verify(str(path), cwd=tmp_path), str(path),
                           "key 'gamma0'", "--recertify")
    assert "PASSED" not in line
    assert os.listdir(tmp_path) == ["d.json"]  # nothing written
    # --recertify re-runs the certificate on the file's data: it fails.
    msg = _load_error(path, recertify=True)
    assert "re-running the certificate on the file's data fails" in msg


_EYE8 = [[float(i == j) for j in range(8)] for i in range(8)]


def _set_everywhere(value):
    def edit(d):
        d["gamma0"] = d["certificate"]["gamma0"] = value
        perf = _check(d, "H-infinity norm")
        perf["threshold"] = value
        perf["tolerance"] = 1e-6 * value
    return edit


def _tolerances(d):
    d["certificate"]["tolerances"]["norm_rtol"] = 1.0
    d["gamma0"] = d["certificate"]["gamma0"] = 1.5
    perf = _check(d, "H-infinity norm")
    perf["threshold"], perf["tolerance"] = 1.5, 1.5


@pytest.mark.parametrize(
    "edit, match",
    [
        # Threshold and tolerance edited too: the recorded worst norm 1.96
        # is above the new gamma0.
        (_set_everywhere(1.5),
         "key 'gamma0': the certificate's check 'H-infinity norm w -> z < "
         "gamma0' measured 1.96"),
        # A value edited, its 'passed' left true: its own numbers fail.
        (lambda d: _check(d, "LMI gramian").update(value=1.0),
         "key 'certificate': check 'LMI gramian: max eigenvalue' says "
         "passed: true, strict: true, but its value 1 < 0"),
        (lambda d: _check(d, "H-infinity").update(threshold=1.5),
         "key 'gamma0': is 2.0 but the certificate's check 'H-infinity norm "
         "w -> z < gamma0' used threshold 1.5"),
        # A looser tolerance than the package's own.
        (_tolerances, "key 'certificate': tolerance 'norm_rtol' = 1"),
        (lambda d: _check(d, "H-infinity").update(tolerance=1.0),
         "key 'certificate': check 'H-infinity norm w -> z < gamma0' used "
         "tolerance 1"),
        # The margin the report prints, edited alone.
        (lambda d: d["certificate"]["margins"].update(performance_norm=0.1),
         "key 'certificate': margin 'performance_norm' = 0.1"),
        # gamma_ub lowered in both places, threshold left.
        (lambda d: d.update(gamma_ub=1.0) or d["certificate"].update(
            gamma_ub=1.0),
         "key 'gamma_ub': is 1.0 but the certificate's check 'max gamma_i "
         "<= gamma_ub' used threshold 5"),
        # The failing check deleted.
        (lambda d: d["certificate"].update(checks=[
            c for c in d["certificate"]["checks"]
            if not c["name"].startswith("H-infinity")]),
         "key 'certificate': no recorded check 'H-infinity norm w -> z < "
         "gamma0'"),
        # A check of a pruned actuator, or no LMI check at all.
        (lambda d: d["certificate"]["checks"].append(dict(
            _check(d, "H2 norm w -> u_0"),
            name="H2 norm w -> u_2 < sqrt(gamma_2)")),
         "key 'actuators': is [0, 1] but the certificate recorded the check "
         "'H2 norm w -> u_2 < sqrt(gamma_2)'"),
        (lambda d: d["certificate"].update(checks=[
            c for c in d["certificate"]["checks"]
            if not c["name"].startswith("LMI")]),
         "key 'certificate': records no LMI check"),
        # The norm of the file and of the certificate changed together.
        (lambda d: d.update(norm="h2", Z=_EYE8) or d[
            "certificate"].update(norm="h2"),
         "key 'norm'"),
        # The actuators' bound sqrt(gamma_i) is the recorded threshold.
        (lambda d: _check(d, "H2 norm w -> u_0").update(threshold=9.0),
         "key 'gammas': gamma_0 = "),
    ],
)
def test_load_refuses_a_certificate_that_does_not_fit(design_dict, tmp_path,
                                                      edit, match):
    d = copy.deepcopy(design_dict)
    edit(d)
    msg = _load_error(_write(tmp_path, d))
    assert match in msg, msg
    assert "--recertify" in msg or "edited" in msg, msg


def test_recertify_accepts_a_loosened_gamma0(design_dict, tmp_path):
    # A specification changed after certification is not trusted without
    # a re-run; the re-run decides (gamma0 = 3 holds with the same data).
    d = copy.deepcopy(design_dict)
    d["gamma0"] = d["certificate"]["gamma0"] = 3.0
    path = _write(tmp_path, d)
    assert "key 'gamma0'" in _load_error(path)
    design = SparseDesign.load(path, recertify=True)
    assert design.certificate.passed and design.certificate.gamma0 == 3.0


# ------------------------------------------------- 25: actuator indices --


@pytest.mark.parametrize(
    "actuators, match",
    [
        ([-1], "-1 is not in 0..3"),
        ([0, 4], "4 is not in 0..3"),
        ([1, 0], "not sorted"),
        ([0, 0, 1], "repeated"),
        ([0, 1.0], "must be a list of 0-based ints"),
        ([0, True], "must be a list of 0-based ints"),
        ({"0": 1}, "must be a list of 0-based ints"),
        ("01", "must be a list of 0-based ints"),
    ],
)
def test_actuator_indices_are_checked_first(design_dict, tmp_path,
                                            actuators, match):
    d = copy.deepcopy(design_dict)
    d["actuators"] = actuators
    msg = _load_error(_write(tmp_path, d))
    assert "key 'actuators'" in msg and match in msg, msg


# --------------------------------------- 10: FIFOs and devices (verify) --


def test_verify_refuses_a_fifo_and_a_device(tmp_path):
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)
    on_fifo, on_zero = _verify_all([str(fifo)], ["/dev/zero"],
                                   cwd=tmp_path)
    _one_line_error(on_fifo, str(fifo), "FIFO")
    _one_line_error(on_zero, "/dev/zero", "character device")
    with pytest.raises(DesignFileError, match="is a directory"):
        SparseDesign.load(tmp_path)


# ------------------------------ 15, 16: huge integers and deep nesting --


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda t: t.replace('"gamma0": 2.0', '"gamma0": ' + "1" * 400),
         "an integer of 400 digits"),
        (lambda t: t.replace('"A": [[[', '"A": [[[' + "9" * 400 + ", ", 1),
         "an integer of 400 digits"),
        (lambda t: t.replace('"model": {', '"model": ' + "[" * 100000
                             + "]" * 100000 + ', "x": {', 1),
         "nested too deeply"),
        (lambda t: "[" * 100000, "nested too deeply"),
    ],
)
def test_huge_integers_and_deep_nesting(design_dict, tmp_path, edit, match):
    text = json.dumps(design_dict)
    edited = edit(text)
    assert edited != text
    path = tmp_path / "d.json"
    path.write_text(edited)
    assert match in _load_error(path)


def test_big_numbers_that_parse_are_refused_by_value(design_dict,
                                                    tmp_path):
    # 18 digits: accepted by the parser; then an edited gamma0 like any
    # other, not an OverflowError.
    d = copy.deepcopy(design_dict)
    d["gamma0"] = 10**17
    assert "key 'gamma0'" in _load_error(_write(tmp_path, d))
    d["gamma0"] = 1e308
    assert "key 'gamma0'" in _load_error(_write(tmp_path, d))


# ---------------------------------------------------------- fuzz test --


def _paths(obj, prefix=()):
    """Every (path, value) in a JSON tree, containers included."""
    yield prefix, obj
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _paths(v, (*prefix, i))


def _get(d, path):
    for k in path:
        d = d[k]
    return d


_REPLACEMENTS = (
    None, True, False, 0, -1, 3, 10**18, -(10**18), 0.5, -0.5, 1e308,
    -1e308, 5e-324, "nan", "inf", "-inf", "x", "", [], [[]], [0], [[0.0]],
    {}, {"a": 1}, [1, 2, 3], [[1.0, 2.0], [3.0]], "0",
)


def _mutate(rng, d, text):
    """One random mutation of a design file: a text (maybe not JSON)."""
    kind = rng.randrange(9)
    if kind == 0:  # truncation
        return text[:rng.randrange(len(text))]
    if kind == 1:  # byte flips
        b = bytearray(text.encode())
        for _ in range(rng.randint(1, 4)):
            b[rng.randrange(len(b))] = rng.randrange(256)
        return b.decode("utf-8", errors="replace")
    if kind == 2:  # a huge integer literal somewhere
        i = rng.randrange(len(text))
        return text[:i] + "1" * rng.choice((19, 400)) + text[i:]
    if kind == 3:  # deep nesting in place of a value
        i = text.index(": ", rng.randrange(len(text) // 2)) + 2
        n = rng.choice((1000, 100000))
        return text[:i] + "[" * n + "]" * n + ", " + text[i:]
    d = copy.deepcopy(d)
    paths = [p for p, _ in _paths(d) if p]
    path = rng.choice(paths)
    parent, key = _get(d, path[:-1]), path[-1]
    if kind == 4 and isinstance(parent, dict):  # a key deleted
        del parent[key]
    elif kind == 5:  # a value swapped with another of the file
        parent[key] = copy.deepcopy(_get(d, rng.choice(paths)))
    elif kind == 6 and isinstance(parent[key], list) and parent[key]:
        # A list shortened or lengthened (mismatched shapes).
        v = parent[key]
        parent[key] = v[:-1] if rng.random() < 0.5 else v + v[-1:]
    elif kind == 7 and isinstance(parent[key], int | float) and not (
            isinstance(parent[key], bool)):
        parent[key] = rng.choice((-1, 0, 1e300, -parent[key],
                                  parent[key] * (1 + 1e-9), "nan"))
    else:  # a type change
        parent[key] = copy.deepcopy(rng.choice(_REPLACEMENTS))
    return json.dumps(d)


def test_fuzz_design_files_fail_in_one_line(design_dict, tmp_path):
    rng = random.Random(15)
    text = json.dumps(design_dict)
    path = tmp_path / "fuzz.json"
    outcomes = {"loaded": 0, "refused": 0}
    for n in range(300):
        mutated = _mutate(rng, design_dict, text)
        path.write_text(mutated)
        try:
            # verify prints the summary of what loads.
            SparseDesign.load(path).summary()
        except (ValueError, OSError) as e:
            msg = str(e)
            assert msg and "\n" not in msg, (n, mutated[:200], msg)
            outcomes["refused"] += 1
        except Exception as e:  # noqa: BLE001 - the point of the test
            pytest.fail(f"mutation {n}: {type(e).__name__}: {e}\n"
                        f"{mutated[:300]}")
        else:
            outcomes["loaded"] += 1
    # Most mutations break the file; a few are harmless (a history entry
    # or a solver statistic changed).
    assert outcomes["refused"] > 200, outcomes


def test_fuzz_verify_subprocesses(design_dict, tmp_path):
    rng = random.Random(1515)
    text = json.dumps(design_dict)
    for n in range(5):
        path = tmp_path / f"fuzz{n}.json"
        path.write_text(_mutate(rng, design_dict, text))
    procs = _verify_all(*([str(tmp_path / f"fuzz{n}.json")]
                          for n in range(5)), cwd=tmp_path)
    for proc in procs:
        assert proc.returncode in (0, 2), proc.stderr
        assert "Traceback" not in proc.stderr, proc.stderr
        if proc.returncode == 2:
            assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    # verify writes nothing.
    assert sorted(os.listdir(tmp_path)) == [f"fuzz{n}.json" for n in range(5)]
