"""Tests of drake_sparse.design.sparse_design: gains, the JSON file,
validation, summary."""

import dataclasses
import json
import math
import os
import re

import numpy as np
import pytest
from conftest import two_oscillators

import drake_sparse.design.sparse_design as design_module
from drake_sparse.certify.certificate import design_fingerprints
from drake_sparse.certify.certify import certify_design
from drake_sparse.common.errors import DesignFileError, ModelMismatchError
from drake_sparse.design.design_file import DESIGN_FORMAT
from drake_sparse.design.history import ReweightIteration
from drake_sparse.design.sparse_design import SparseDesign
from drake_sparse.lmi.synthesis import solve_sparse_lmi
from drake_sparse.model.lpv import AffineLpvModel


def make_design(norm="h2", scheduled=True, actuators=(0, 1)):
    model = two_oscillators()
    sol = solve_sparse_lmi(model, norm=norm, gamma0=2.0, gamma_ub=5.0,
                           actuators=list(actuators), scheduled=scheduled)
    cert = certify_design(model, norm=norm, gamma0=2.0, X=sol.X, W=sol.W,
                          gammas=sol.gammas, Z=sol.Z,
                          actuators=sol.actuators, num_samples=8,
                          gamma_ub=5.0, solver_status=sol.status)
    history = [ReweightIteration(
        iteration=0, weights=[1.0, 1.0, 0.0, 0.0],
        gammas=sol.gammas.tolist(), objective=sol.objective,
        active_set=list(sol.actuators), solve_time=sol.wall_time,
        status=sol.status, stage="final",
    )]
    return SparseDesign(
        norm=norm, gamma0=2.0, gamma_ub=5.0, actuators=sol.actuators,
        gammas=sol.gammas, X=sol.X, W=sol.W, Z=sol.Z, model=model,
        scheduled=scheduled, history=history,
        solver_stats={"solver": sol.solver, "wall_time": sol.wall_time,
                      "inf_value": math.inf},
        certificate=cert,
    )


@pytest.fixture(scope="module")
def design():
    return make_design()


def test_gain_is_w_times_x_inverse(design):
    X_inv = np.linalg.inv(design.X)
    for rho in (0.0, 0.3, 1.0, 2.5):  # 2.5: outside the box, not clipped
        W = design.W[0] + rho * design.W[1]
        np.testing.assert_allclose(design.gain([rho]), W @ X_inv,
                                   rtol=1e-10, atol=1e-12)
    K = design.gain_coefficients()
    assert K.shape == (2, 4, 4)
    # Pruned actuators: exact zeros in every coefficient.
    assert np.all(K[:, 2:, :] == 0.0)
    np.testing.assert_allclose(K[0] + 0.3 * K[1], design.gain([0.3]),
                               rtol=1e-12, atol=1e-14)
    with pytest.raises(ValueError, match="rho must have 1 entries"):
        design.gain([0.1, 0.2])


def test_constant_gain_design():
    d = make_design(norm="hinf", scheduled=False)
    assert d.W.shape == (1, 4, 4)
    assert d.certificate.passed, d.certificate.failures
    np.testing.assert_array_equal(d.gain([0.0]), d.gain([1.0]))
    np.testing.assert_array_equal(d.gain(), d.gain_coefficients()[0])


def test_json_round_trip_is_exact(design, tmp_path):
    path = design.save(tmp_path / "design.json")
    # Readable by others (mkstemp's 0600 is not kept); mode as umask gives.
    mask = os.umask(0o022)
    os.umask(mask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask
    text = path.read_text()
    json.loads(text)  # strict JSON (no NaN/Infinity tokens)
    assert "Infinity" not in text and "NaN" not in text
    back = SparseDesign.load(path)
    for name in ("X", "W", "gammas", "Z"):
        np.testing.assert_array_equal(getattr(back, name),
                                      getattr(design, name))
    for name in ("A", "Bu", "Bw", "Cz", "Du", "Dw", "rho_lower", "rho_upper"):
        np.testing.assert_array_equal(getattr(back.model, name),
                                      getattr(design.model, name))
    assert back.model.parameter_names == design.model.parameter_names
    assert back.model.name == design.model.name
    assert (back.norm, back.gamma0, back.gamma_ub, back.scheduled) == (
        design.norm, design.gamma0, design.gamma_ub, design.scheduled)
    assert back.actuators == design.actuators
    assert back.history == design.history
    assert back.solver_stats == design.solver_stats
    assert back.solver_stats["inf_value"] == math.inf
    assert back.certificate == design.certificate
    np.testing.assert_array_equal(back.gain_coefficients(),
                                  design.gain_coefficients())
    # Saving the loaded design gives the same bytes.
    assert back.save(tmp_path / "again.json").read_text() == text


def test_file_is_self_contained(design, tmp_path):
    # Re-verify the saved design from the raw JSON with numpy only: the
    # Gramian bound He(A X + Bu W) + Bw Bw^T < 0 at both vertices.
    d = json.loads(design.save(tmp_path / "d.json").read_text())
    assert d["format"] == DESIGN_FORMAT and d["version"] == 1
    X = np.array(d["X"])
    W = np.array(d["W"])
    A = np.array(d["model"]["A"])
    Bu = np.array(d["model"]["Bu"])
    Bw = np.array(d["model"]["Bw"])
    for rho in (d["model"]["rho_lower"][0], d["model"]["rho_upper"][0]):
        M = (A[0] + rho * A[1]) @ X + Bu[0] @ (W[0] + rho * W[1])
        L = M + M.T + Bw[0] @ Bw[0].T
        assert np.max(np.linalg.eigvalsh(L)) < 0
    K = np.array(d["gain_coefficients"])
    np.testing.assert_allclose(K[0], W[0] @ np.linalg.inv(X), rtol=1e-9,
                               atol=1e-12)


def test_every_key_is_documented(design):
    doc = design_module.__doc__
    for key in design.to_dict():
        assert f"``{key}``" in doc, key
    for key in design.model.to_dict():
        assert f"``{key}``" in doc, key


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda d: d.pop("X"), r"missing keys \['X'\]"),
        (lambda d: d.update(format="other"), "key 'format'"),
        (lambda d: d.update(version=2), "key 'version'"),
        (lambda d: d.update(norm="h3"), "key 'norm'"),
        (lambda d: d.update(gamma0=-1.0), "key 'gamma0'"),
        (lambda d: d.update(scheduled="yes"), "key 'scheduled'"),
        (lambda d: d.update(actuators=[0.5]), "key 'actuators'"),
        (lambda d: d.update(X=np.eye(3).tolist()), "key 'X'"),
        (lambda d: d["W"].pop(), "W must have shape"),
        (lambda d: d.update(gammas=[1.0, "a", 0, 0]), "key 'gammas'"),
        (lambda d: d["model"].pop("Bu"), "key 'model'"),
        (lambda d: d["gain_coefficients"][0][0].__setitem__(0, [9.0] * 4),
         "key 'gain_coefficients'"),
        (lambda d: d.update(certificate={"passed": 1}), "key 'certificate'"),
        (lambda d: d.update(history=[{"iteration": 0}]), "key 'history'"),
    ],
)
def test_corrupted_design_gives_clear_error(design, tmp_path, edit, match):
    d = design.to_dict()
    edit(d)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(d))
    with pytest.raises(DesignFileError, match=match) as info:
        SparseDesign.load(path)
    assert str(path) in str(info.value)


def test_truncated_file_gives_clear_error(design, tmp_path):
    path = design.save(tmp_path / "d.json")
    text = path.read_text()
    path.write_text(text[: len(text) // 2])
    with pytest.raises(DesignFileError, match="not valid JSON"):
        SparseDesign.load(path)


def test_save_is_atomic(design, tmp_path, monkeypatch):
    path = design.save(tmp_path / "d.json")
    before = path.read_bytes()

    def broken_replace(src, dst):
        raise OSError("disk full (simulated)")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="simulated"):
        design.save(path)
    monkeypatch.undo()
    # The old file is intact and no temporary file is left behind.
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["d.json"]
    # A design that cannot be serialised never touches the file either.
    bad = make_design()
    bad.solver_stats["oops"] = object()
    with pytest.raises(TypeError):
        bad.save(path)
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["d.json"]


def test_construction_validates(design):
    W = design.W.copy()
    W[0, 3, 1] = 1e-9
    with pytest.raises(ValueError, match="actuator 3 is not active"):
        SparseDesign(**{**vars(design), "W": W})
    with pytest.raises(ValueError, match="W must have shape"):
        SparseDesign(**{**vars(design), "W": design.W[:1],
                        "scheduled": True, "gammas": design.gammas})
    with pytest.raises(ValueError, match="Z is required"):
        SparseDesign(**{**vars(design), "Z": None})
    with pytest.raises(ValueError, match="norm must be"):
        SparseDesign(**{**vars(design), "norm": "l1"})


def test_summary_reports_design_and_certificate(design):
    text = design.summary()
    assert "H2" in text and "PASSED" in text
    assert "active           [0, 1] (2 of 4)" in text
    # gamma_i and sqrt(gamma_i) of actuator 0, as printed in the table.
    g0 = design.gammas[0]
    row = next(r for r in text.splitlines() if re.match(r"\s+0\s+yes", r))
    assert f"{g0:.6g}" in row and f"{math.sqrt(g0):.6g}" in row
    assert "min eig X" in text and "LMI gramian" in text
    assert "1 LMI solves" in text


def test_codec_round_trip_and_strict_json():
    from drake_sparse.common.codec import decode, encode

    value = {"a": np.array([[1.5, np.inf], [-np.inf, np.nan]]),
             "b": (np.int64(3), np.float32(0.25), np.bool_(True)),
             "c": "text", 4: None}
    text = json.dumps(encode(value), allow_nan=False)
    back = decode(json.loads(text))
    assert back["b"] == [3, 0.25, True] and back["c"] == "text"
    assert back["4"] is None
    a = np.array(back["a"])
    assert a[0, 0] == 1.5 and a[0, 1] == math.inf and a[1, 0] == -math.inf
    assert math.isnan(a[1, 1])
    # Only the three exact strings are numbers; others stay strings.
    assert decode(["Inf", "infinity", "nan"])[:2] == ["Inf", "infinity"]



# ------------------------------------------- load refuses what is unsafe --


def _set(d, path, value):
    """d[path[0]][path[1]]... = value."""
    for k in path[:-1]:
        d = d[k]
    d[path[-1]] = value


def _scale(d, path, factor):
    for k in path[:-1]:
        d = d[k]
    d[path[-1]] *= factor


@pytest.mark.parametrize(
    "edit, match",
    [
        # The certificate.
        (lambda d: d.update(certificate=None),
         "key 'certificate': missing"),
        (lambda d: d["certificate"].update(passed=False, failures=["bad"]),
         r"key 'certificate': says passed: false \(bad\)"),
        (lambda d: d["certificate"].update(failures=["bad"]),
         r"key 'certificate': says passed: true but records a failure "
         r"\(bad\)"),
        (lambda d: next(c for c in d["certificate"]["checks"]
                        if c["name"].startswith("LMI gramian")).update(
                            passed=False),
         "key 'certificate': says passed: true but records a failure "
         "\\(check 'LMI gramian: max eigenvalue'\\)"),
        # X: not symmetric (1e-3 >> 1e-9 max |X|), not positive definite.
        (lambda d: _set(d, ["X", 0, 1], d["X"][0][1] + 1e-3),
         "key 'X': not symmetric"),
        (lambda d: d.update(X=(-np.array(d["X"])).tolist()),
         "key 'X': not positive definite"),
        # The model's matrices and box, edited after certification.
        (lambda d: _scale(d, ["model", "A", 0, 2, 0], 1.01),
         r"key 'model' \(model.A\): differs from the data its certificate"),
        (lambda d: _set(d, ["model", "Bu", 0, 2, 0], 0.5),
         r"key 'model' \(model.Bu\)"),
        (lambda d: _set(d, ["model", "rho_upper"], [2.0]),
         r"key 'model' \(model.rho_upper\)"),
        # The specification.
        (lambda d: d.update(gamma0=3.0),
         "key 'gamma0': is 3.0 but the certificate checked 2.0"),
        (lambda d: d.update(norm="hinf"), "key 'norm': is 'hinf'"),
        (lambda d: d.update(gamma_ub=100.0),
         "key 'gamma_ub': is 100.0 but the certificate checked 5.0"),
        # gamma_i: negative, above gamma_ub, non-zero on a pruned actuator,
        # zero on an active one.
        (lambda d: _set(d, ["gammas", 1], -0.1),
         "key 'gammas': gamma_1 = -0.1 is negative"),
        (lambda d: _set(d, ["gammas", 0], 6.0),
         "key 'gammas': gamma_0 = 6 is above gamma_ub = 5"),
        (lambda d: d.update(gamma_ub=0.3),
         "key 'gammas': gamma_0 = .* is above gamma_ub = 0.3"),
        (lambda d: _set(d, ["gammas", 2], 0.1),
         "key 'gammas': actuator 2 is pruned but gamma_2 = 0.1"),
        (lambda d: d.update(actuators=[0, 1, 2]),
         "key 'gammas': actuator 2 is active but gamma_2 = 0"),
        # Pruned actuators with a gain.
        (lambda d: _set(d, ["W", 0, 2, 0], 0.1),
         "key 'W': actuator 2 is pruned"),
        (lambda d: _set(d, ["gain_coefficients", 0, 3, 1], 0.1),
         "key 'gain_coefficients': actuator 3 is pruned"),
        (lambda d: _scale(d, ["Z", 0, 0], 1.0 + 1e-12),
         r"key 'Z': differs from the data its certificate checked"),
    ],
)
def test_load_refuses_unsafe_design(design, tmp_path, edit, match):
    d = json.loads(json.dumps(design.to_dict()))
    edit(d)
    path = tmp_path / "edited.json"
    path.write_text(json.dumps(d))
    with pytest.raises(DesignFileError, match=match) as info:
        SparseDesign.load(path)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(f"design file {path}: key ")


def _consistent_edit(design, W):
    """A file whose W was changed with gains and fingerprints made to fit:
    only re-running the certificate can tell."""
    d = json.loads(json.dumps(design.to_dict()))
    d["W"] = W.tolist()
    X_inv = np.linalg.inv(design.X)
    d["gain_coefficients"] = np.stack([Wj @ X_inv for Wj in W]).tolist()
    d["certificate"]["fingerprints"] = design_fingerprints(
        design.model, X=design.X, W=W, gammas=design.gammas, Z=design.Z)
    return d


def test_recertify_reruns_the_certificate(design, tmp_path):
    path = design.save(tmp_path / "good.json")
    back = SparseDesign.load(path, recertify=True)
    # Same data, same points (2 vertices + 8 samples of the same seed):
    # the fresh certificate is the stored one, number for number.
    assert back.certificate == design.certificate
    # W tripled (the gains' bounds no longer hold), everything else made
    # to fit: load's cheap checks pass, the certificate does not.
    W = 3.0 * design.W
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(_consistent_edit(design, W)))
    assert SparseDesign.load(bad).certificate.passed  # the stored claim
    with pytest.raises(DesignFileError,
                       match="re-running the certificate on the file's "
                             "data fails: LMI"):
        SparseDesign.load(bad, recertify=True)


def test_old_certificate_without_fingerprints_is_rerun(design, tmp_path):
    d = json.loads(json.dumps(design.to_dict()))
    for key in ("checks", "solver_status", "fingerprints", "seed",
                "gamma_ub"):
        del d["certificate"][key]
    path = tmp_path / "old.json"
    path.write_text(json.dumps(d))
    back = SparseDesign.load(path)
    # Re-run on the file's data: the same numbers as the original.
    assert back.certificate.fingerprints == design.certificate.fingerprints
    assert back.certificate.margins == design.certificate.margins
    # An old file with an edited model is refused by the re-run: stiffness
    # of mass 0 flipped to -3 (the design's gain cannot hold it).
    d["model"]["A"][0][2][0] = 3.0
    path.write_text(json.dumps(d))
    with pytest.raises(DesignFileError, match="re-running the certificate"):
        SparseDesign.load(path)


def test_allow_uncertified_reads_for_inspection(design, tmp_path):
    d = design.to_dict()
    d["certificate"] = None
    path = tmp_path / "uncertified.json"
    path.write_text(json.dumps(d))
    back = SparseDesign.load(path, allow_uncertified=True)
    assert back.certificate is None
    np.testing.assert_array_equal(back.X, design.X)
    # The other checks still apply.
    d["gammas"][1] = -1.0
    path.write_text(json.dumps(d))
    with pytest.raises(DesignFileError, match="key 'gammas'"):
        SparseDesign.load(path, allow_uncertified=True)


@pytest.mark.parametrize(
    "content, match",
    [
        (b"\xff\xfe{\x00", "not UTF-8 text \\(byte 0xff at offset 0\\)"),
        (b'{"a": NaN}', "not valid JSON \\(NaN is not strict JSON"),
        (b"", "not valid JSON"),
    ],
)
def test_unreadable_content_is_one_line(tmp_path, content, match):
    path = tmp_path / "x.json"
    path.write_bytes(content)
    with pytest.raises(DesignFileError, match=match) as info:
        SparseDesign.load(path)
    assert "\n" not in str(info.value)
    with pytest.raises(DesignFileError, match="is a directory"):
        SparseDesign.load(tmp_path)


# ------------------------------------------------------- model matching --


def _model_with(model, **changes):
    kw = {n: getattr(model, n) for n in ("A", "Bu", "Bw", "Cz", "Du", "Dw",
                                         "rho_lower", "rho_upper")}
    kw.update(changes)
    return AffineLpvModel(**kw)


def test_check_model_accepts_the_same_plant_up_to_rounding(design):
    m = design.model
    design.check_model(m)
    # 1e-12 relative on every entry (a rebuild elsewhere): accepted.
    design.check_model(_model_with(m, A=m.A * (1 + 1e-12)))
    # A smaller box is covered by the certificate.
    design.check_model(_model_with(m, rho_upper=[0.5]))


def test_check_model_names_the_first_difference(design):
    m = design.model
    A = m.A.copy()
    A[1, 2, 0] = -1.01  # the rho_0 coefficient of the stiffness term
    with pytest.raises(ModelMismatchError,
                       match=r"A differs .* coefficient 1 \(rho_0 term\) "
                             r"at entry \(2, 0\): -1.01 vs -1 "):
        design.check_model(_model_with(m, A=A))
    # 2e-6 relative is beyond the default rtol = 1e-6 ...
    Bw = m.Bw * (1 + 2e-6)
    with pytest.raises(ModelMismatchError, match="the plant's Bw differs"):
        design.check_model(_model_with(m, Bw=Bw))
    # ... and within a looser one.
    design.check_model(_model_with(m, Bw=Bw), rtol=1e-5)
    with pytest.raises(ModelMismatchError,
                       match=r"box for rho_0 is \[0, 2\], outside the "
                             r"design's \[0, 1\]"):
        design.check_model(_model_with(m, rho_upper=[2.0]))
    with pytest.raises(ModelMismatchError, match="the plant has nx = 2"):
        design.check_model(AffineLpvModel(
            A=-np.eye(2), Bu=np.ones((2, 4)), Bw=np.ones((2, 2)),
            Cz=np.eye(2), Du=np.zeros((2, 4)), Dw=np.zeros((2, 2))))
    with pytest.raises(ValueError, match="must be an AffineLpvModel"):
        design.check_model("wing")


def test_summary_marks_reduced_accuracy_solve(design):
    assert "solver status (final solve): Solved\n" in design.summary() + "\n"
    cert = dataclasses.replace(design.certificate,
                               solver_status="AlmostSolved")
    d = dataclasses.replace(design, certificate=cert)
    line = next(r for r in d.summary().splitlines() if "solver status" in r)
    assert "AlmostSolved   [!] not a full-accuracy solve" in line
    counts = next(r for r in d.summary().splitlines() if "checks:" in r)
    n = len(cert.checks)
    assert counts.strip() == (
        f"checks: {n} passed strictly, 0 only within tolerance, 0 failed")


def test_check_model_refuses_another_wing():
    # The case: a design for one wing run on another. Only the
    # model matters to check_model, so the design's numbers are a
    # placeholder (X = I, no active actuator).
    from drake_sparse.wing.lpv import wing_lpv_model
    from drake_sparse.wing.plant import WingParams

    params = WingParams()
    model = wing_lpv_model(params)
    nx, nu, p = model.nx, model.nu, model.num_params
    d = SparseDesign(norm="hinf", gamma0=1.0, gamma_ub=1.0, actuators=[],
                     gammas=np.zeros(nu), X=np.eye(nx),
                     W=np.zeros((1 + p, nu, nx)), Z=None, model=model,
                     scheduled=True)
    d.check_model(wing_lpv_model(params))  # rebuilt: equal bit for bit
    heavier = dataclasses.replace(params, mass=1.01 * params.mass)
    # 1 % more mass changes entries by about 1e-2 relative (>> 1e-6).
    with pytest.raises(ModelMismatchError, match="the plant's A differs"):
        d.check_model(wing_lpv_model(heavier))
    two_bars = dataclasses.replace(params, num_bars=2)
    with pytest.raises(ModelMismatchError,
                       match=f"the plant has nx = 4, the design's model "
                             f"{model.name} has nx = {nx}"):
        d.check_model(wing_lpv_model(two_bars))


def test_summary_lists_checks_passed_only_within_tolerance(design):
    # A certificate whose trace check held within tolerance only (as
    # tests/certify/test_certify.py produces with gamma0^2 = tr(Z) (1 - 5e-8)).
    from drake_sparse.certify.certificate import check_record

    tr = float(np.trace(design.Z))
    rec = check_record("trace(Z) < gamma0^2", tr, "<", tr * (1 - 5e-8),
                       1e-7 * tr)
    assert rec["passed"] and not rec["strict"]
    checks = [c for c in design.certificate.checks
              if c["name"] != "trace(Z) < gamma0^2"] + [rec]
    d = dataclasses.replace(design, certificate=dataclasses.replace(
        design.certificate, checks=checks))
    lines = d.summary().splitlines()
    n = len(checks)
    assert f"  checks: {n - 1} passed strictly, 1 only within tolerance, " \
           "0 failed" in lines
    line = next(r for r in lines if "WITHIN TOLERANCE" in r)
    assert line.startswith(f"  WITHIN TOLERANCE: trace(Z) < gamma0^2 = "
                           f"{tr:.9g}, required < {tr * (1 - 5e-8):.9g}")
    assert "not strict at 1 of 1 points" in line


def test_check_model_can_compare_the_physical_plant_only(design):
    # Other performance weights (Cz, Du) and a larger box: refused by
    # default, accepted when only A, Bu, Bw are compared without the box.
    m = design.model
    other = _model_with(m, Cz=2.0 * m.Cz, Du=3.0 * m.Du, rho_upper=[4.0])
    with pytest.raises(ModelMismatchError, match="the plant's Cz differs"):
        design.check_model(other)
    design.check_model(other, matrices=("A", "Bu", "Bw"), box=False)
    with pytest.raises(ModelMismatchError, match="box for rho_0"):
        design.check_model(other, matrices=("A", "Bu", "Bw"))
    A = m.A.copy()
    A[0, 2, 0] = -1.5
    with pytest.raises(ModelMismatchError, match="the plant's A differs"):
        design.check_model(_model_with(m, A=A), matrices=("A",), box=False)
    with pytest.raises(ValueError, match="matrices must be among"):
        design.check_model(m, matrices=("K",))


def test_repr_is_one_readable_line(design):
    # print(design) says what the design is, without dumping X and W
    # (issue 17, small things); summary() stays the full table.
    text = repr(design)
    assert "\n" not in text and len(text) < 200
    assert text.startswith("SparseDesign(norm=")
    assert f"actuators={list(design.actuators)}" in text
    assert "certified=" in text and "X=" not in text
