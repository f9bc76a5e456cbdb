"""Tests of the LPV model file (model_file.py) and ``design --model-file``.

Reference values: the hand-written example's matrices are read back and
compared entry by entry with docs/file-formats.md's text; error messages are the
documented one-line form.
"""

import copy
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import two_oscillators

from drake_sparse.common.errors import ModelFileError
from drake_sparse.design.sparse_design import SparseDesign
from drake_sparse.model.lpv import AffineLpvModel
from drake_sparse.model.model_file import (
    load_lpv_model,
    lpv_model_from_dict,
    save_lpv_model,
)
from drake_sparse.sparsity.reweighting import design_sparse_actuators

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "model_files" / "mass_spring.json"


def _readme_json():
    text = (ROOT / "docs" / "file-formats.md").read_text(encoding="utf-8")
    section = text.split("## LPV model file", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```json\n(.*?)```", section, flags=re.S)
    assert len(blocks) == 1
    return blocks[0]


def test_readme_example_is_the_example_file_and_loads():
    assert _readme_json() == EXAMPLE.read_text(encoding="utf-8")
    m = load_lpv_model(EXAMPLE)
    assert (m.nx, m.nu, m.nw, m.nz, m.num_params) == (2, 3, 1, 5, 1)
    assert m.name == "mass_spring"
    assert m.parameter_names == ("extra_stiffness",)
    # A(rho) = A0 + rho A1 with the stiffness 1 + rho (by hand).
    np.testing.assert_array_equal(
        m.evaluate([0.5]).A, [[0.0, 1.0], [-1.5, -0.2]]
    )
    # A constant matrix gets zero coefficients.
    np.testing.assert_array_equal(m.Bu[1], 0.0)


@pytest.mark.parametrize("suffix", [".json", ".npz"])
def test_round_trip_is_exact(tmp_path, suffix):
    m = two_oscillators()
    path = save_lpv_model(m, tmp_path / f"m{suffix}")
    back = load_lpv_model(path)
    for k in ("A", "Bu", "Bw", "Cz", "Du", "Dw", "rho_lower", "rho_upper"):
        np.testing.assert_array_equal(getattr(back, k), getattr(m, k))
    assert back.parameter_names == m.parameter_names
    assert back.name == m.name
    with pytest.raises(FileExistsError, match="overwrite=True"):
        save_lpv_model(m, path)
    save_lpv_model(m, path, overwrite=True)


def test_lti_model_without_box(tmp_path):
    d = json.loads(EXAMPLE.read_text())
    for k in ("rho_lower", "rho_upper", "parameter_names"):
        del d[k]
    d["A"] = d["A"][0]
    m = lpv_model_from_dict(d)
    assert m.num_params == 0 and m.is_lti


def test_design_file_model_is_read(tmp_path):
    # The design file's "model" object is the same format.
    m = load_lpv_model(EXAMPLE)
    d = {"format": "drake_sparse.SparseDesign", "model": m.to_dict()}
    path = tmp_path / "design.json"
    path.write_text(json.dumps(d))
    np.testing.assert_array_equal(load_lpv_model(path).A, m.A)


def _bad(mutate):
    d = json.loads(EXAMPLE.read_text())
    mutate(d)
    return d


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda d: d["Du"].__setitem__(
            slice(None), [r[:2] for r in d["Du"]]),
         "key 'Du': shape (5, 2), expected (5, 3) (nz = 5 from 'Cz', nu = 3 "
         "from 'Bu')"),
        (lambda d: d["A"][1].append([0.0, 0.0]),
         "key 'A'[1]: shape (3, 2) differs from key 'A'[0] (2, 2) (ragged "
         "list)"),
        (lambda d: d["Bw"].append([1.0]),
         "key 'Bw': shape (3, 1), expected (2, 1) (nx = 2 from 'A', nw = 1 "
         "from 'Bw')"),
        (lambda d: d["Cz"][0].__setitem__(1, "x"),
         "key 'Cz'[0][1]: must be a number, got 'x'"),
        (lambda d: d["Bu"][1].__setitem__(0, float("nan")),
         "key 'Bu'[1][0]: not finite (nan)"),
        (lambda d: d.__setitem__("A", [d["A"][0]] * 3),
         "key 'A': 3 coefficient matrices, expected 1 (constant) or 1 + p "
         "= 2"),
        (lambda d: d.__setitem__("rho_upper", [0.0]),
         "key 'rho_lower'[0]: 0.0 is not below rho_upper[0] = 0.0"),
        (lambda d: d.pop("Dw"), "key 'Dw': missing"),
        (lambda d: d.__setitem__("Bw ", 1), "key 'Bw ': unknown"),
        (lambda d: d.__setitem__("parameter_names", ["a", "b"]),
         "key 'parameter_names': 2 names for p = 1"),
    ],
)
def test_first_wrong_key_is_named(mutate, message):
    with pytest.raises(ModelFileError) as e:
        lpv_model_from_dict(_bad(mutate))
    assert message in str(e.value)
    assert "\n" not in str(e.value)


def test_file_errors_name_the_file(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"A": [[NaN]]}')
    with pytest.raises(ModelFileError,
                       match=r"bad.json: not valid JSON \(NaN is not strict"):
        load_lpv_model(bad)
    bad.write_text("{")
    with pytest.raises(ModelFileError, match=r"bad.json: not valid JSON"):
        load_lpv_model(bad)
    with pytest.raises(FileNotFoundError, match="no such file"):
        load_lpv_model(tmp_path / "missing.json")


def test_design_file_load_still_names_the_model_key():
    d = json.loads(EXAMPLE.read_text())
    bad = copy.deepcopy(d)
    bad["Bw"] = [[1.0]]
    with pytest.raises(ValueError, match=r"key 'Bw': shape \(1, 1\)"):
        AffineLpvModel.from_dict(bad)
    # And a design file with that model (design.py wraps the message).
    design = design_sparse_actuators(
        lpv_model_from_dict(d), norm="hinf", gamma0=1.0, gamma_ub=196.0,
        progress=None, num_samples=0,
    )
    dd = design.to_dict()
    dd["model"] = bad
    with pytest.raises(ValueError, match=r"key 'model': key 'Bw': shape"):
        SparseDesign.from_dict(dd)


def _cli(*args, cwd):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run(
        [sys.executable, "-m", "drake_sparse.cli", "design", *args],
        cwd=cwd, env=env, capture_output=True, text=True, timeout=300,
    )


def test_cli_designs_from_the_readme_model_file(tmp_path):
    out = tmp_path / "d.json"
    r = _cli("--model-file", str(EXAMPLE), "--gamma0", "1",
             "--sqrt-gamma-ub", "14", "-o", str(out), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "model file" in r.stdout and "mass_spring" in r.stdout
    design = SparseDesign.load(out)
    assert design.certificate.passed
    # The stiffness only makes the loop easier; the full-strength force
    # alone meets gamma0 = 1 (regression value of this run: [0]).
    assert design.actuators == [0]
    assert design.certificate.margins["performance_norm"] <= 1.0
    np.testing.assert_array_equal(design.model.A, load_lpv_model(EXAMPLE).A)


def test_cli_refuses_wing_flags_and_bad_files(tmp_path):
    r = _cli("--model-file", str(EXAMPLE), "--num-bars", "3",
             "-o", str(tmp_path / "d.json"), cwd=tmp_path)
    assert r.returncode == 2
    assert "--num-bars describes the wing" in r.stderr
    assert "Traceback" not in r.stderr
    bad = tmp_path / "bad.json"
    d = json.loads(EXAMPLE.read_text())
    d["Cz"] = d["Cz"][:2]
    bad.write_text(json.dumps(d))
    r = _cli("--model-file", str(bad), "-o", str(tmp_path / "d.json"),
             cwd=tmp_path)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1, r.stderr
    assert "key 'Du': shape (5, 3), expected (2, 3)" in r.stderr
    assert not (tmp_path / "d.json").exists()


def test_cli_robust_design_when_bu_depends_on_rho(tmp_path):
    d = json.loads(EXAMPLE.read_text())
    d["Bu"] = [d["Bu"], [[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]]]
    f = tmp_path / "varying.json"
    f.write_text(json.dumps(d))
    out = tmp_path / "d.json"
    r = _cli("--model-file", str(f), "--gamma0", "1", "-o", str(out),
             cwd=tmp_path)
    assert r.returncode == 2
    assert "Bu of" in r.stderr and "--scheduling robust" in r.stderr
    r = _cli("--model-file", str(f), "--gamma0", "1", "--scheduling",
             "robust", "-o", str(out), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    design = SparseDesign.load(out)
    assert design.certificate.passed and not design.scheduled


def test_readme_drake_example_runs():
    # docs/models.md's "Models from python-control, scipy and Drake" block,
    # run as written: a URDF string to a certified design.
    text = (ROOT / "docs" / "models.md").read_text(encoding="utf-8")
    section = text.split("## Models from python-control, scipy and Drake",
                         1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert len(blocks) == 1
    scope = {}
    exec(compile(blocks[0], "docs/models.md", "exec"), scope)
    design = scope["design"]
    assert design.certificate.passed
    assert scope["loop"].ninputs == 1
    # z = [x weighted; 0.1 u]: 4 + 2 outputs.
    assert scope["loop"].noutputs == 6


@pytest.mark.parametrize(
    "module", ["model.lpv", "model.model_file", "model.interop",
               "systems.from_drake", "systems.point_forces"])
def test_docstring_examples_run(module):
    import doctest
    import importlib

    mod = importlib.import_module(f"drake_sparse.{module}")
    result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS)
    assert result.failed == 0
    assert module == "systems.point_forces" or result.attempted > 0
