"""Packaging: data files and type information ship with the package."""

import fnmatch
import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from drake_sparse.common.resources import model_path, models_dir

ROOT = Path(__file__).resolve().parents[2]


def _setuptools():
    with open(ROOT / "pyproject.toml", "rb") as f:
        return tomllib.load(f)["tool"]["setuptools"]


def test_pyproject_ships_models_and_py_typed():
    tool = _setuptools()
    assert "drake_sparse.models" in tool["packages"]
    assert tool["package-dir"]["drake_sparse.models"] == "models"
    data = tool["package-data"]
    assert "py.typed" in data["drake_sparse"]
    assert (ROOT / "drake_sparse" / "py.typed").is_file()
    # Every file of models/ matches a package-data pattern.
    files = sorted(p.name for p in (ROOT / "models").iterdir() if p.is_file())
    assert "study.yaml" in files
    unshipped = [
        f
        for f in files
        if not any(fnmatch.fnmatch(f, g) for g in data["drake_sparse.models"])
    ]
    assert unshipped == []


def test_model_path_in_a_checkout():
    assert models_dir() == ROOT / "models"
    assert model_path("study.yaml") == ROOT / "models" / "study.yaml"
    with pytest.raises(FileNotFoundError, match="no_such.yaml"):
        model_path("no_such.yaml")


@pytest.mark.slow
def test_non_editable_install_finds_the_default_scenario(tmp_path):
    # A real (non-editable) install into a folder, then the package used
    # from there in another working directory: the CLI's default scenario
    # is the installed copy and loads to the defaults.
    # From a copy of the sources, so the build's files stay out of the
    # checkout.
    source = tmp_path / "src"
    for name in ("pyproject.toml", "README.md", "drake_sparse", "models"):
        source.mkdir(exist_ok=True)
        copy = shutil.copytree if (ROOT / name).is_dir() else shutil.copy
        copy(ROOT / name, source / name)
    target = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "-q",
         "--target", str(target), str(source)],
        check=True, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert (target / "drake_sparse" / "models" / "study.yaml").is_file()
    assert (target / "drake_sparse" / "py.typed").is_file()
    code = (
        "import drake_sparse\n"
        "from drake_sparse.cli.arguments import default_scenario\n"
        "from drake_sparse.workflows.study_config import (\n"
        "    StudyConfig, load_study_config)\n"
        "path = default_scenario()\n"
        "assert load_study_config(path) == StudyConfig()\n"
        "print(drake_sparse.__file__); print(path)\n"
    )
    env = dict(os.environ)
    env["PYTHONPATH"] = str(target)
    out = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path, env=env, check=True, capture_output=True, text=True,
    )  # fmt: skip
    module, scenario = out.stdout.split()
    assert Path(module).is_relative_to(target)
    assert Path(scenario) == target / "drake_sparse" / "models" / "study.yaml"
