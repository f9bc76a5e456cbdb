"""Tests of drake_sparse.design: gains, the JSON file, validation, summary."""

import json
import math
import os
import re

import numpy as np
import pytest
from conftest import two_oscillators

import drake_sparse.design as design_module
from drake_sparse.certify import certify_design
from drake_sparse.design import (
    DESIGN_FORMAT,
    DesignFileError,
    ReweightIteration,
    SparseDesign,
)
from drake_sparse.synthesis import solve_sparse_lmi


def make_design(norm="h2", scheduled=True, actuators=(0, 1)):
    model = two_oscillators()
    sol = solve_sparse_lmi(model, norm=norm, gamma0=2.0, gamma_ub=5.0,
                           actuators=list(actuators), scheduled=scheduled)
    cert = certify_design(model, norm=norm, gamma0=2.0, X=sol.X, W=sol.W,
                          gammas=sol.gammas, Z=sol.Z,
                          actuators=sol.actuators, num_samples=8)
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

    monkeypatch.setattr(design_module.os, "replace", broken_replace)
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
    from drake_sparse.codec import decode, encode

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
