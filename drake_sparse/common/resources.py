"""Data files shipped with the package (the top-level ``models/`` folder).

An installed package holds them in ``drake_sparse/models`` (pyproject maps
the folder there); a source checkout has them in ``<repo>/models``.

Examples
--------
>>> model_path("study.yaml").name
'study.yaml'
"""

import importlib.util
from pathlib import Path

__all__ = ["model_path", "models_dir"]


def models_dir() -> Path:
    """The folder of the shipped data files.

    Raises
    ------
    FileNotFoundError
        If neither the installed ``drake_sparse/models`` nor a checkout's
        ``models/`` exists.
    """
    # drake_sparse.models is a data-only (namespace) package: its folders
    # are its search locations.
    spec = importlib.util.find_spec("drake_sparse.models")
    installed = (
        [Path(p) for p in (spec.submodule_search_locations or [])]
        if spec is not None
        else []
    )
    # This file is <checkout>/drake_sparse/common/resources.py.
    checkout = Path(__file__).resolve().parents[2] / "models"
    for folder in [*installed, checkout]:
        if folder.is_dir():
            return folder
    raise FileNotFoundError(
        f"drake_sparse's data folder is missing (looked in "
        f"{[str(p) for p in installed]} and {checkout})"
    )


def model_path(name: str) -> Path:
    """The path of a shipped data file, e.g. ``model_path("study.yaml")``.

    Raises
    ------
    FileNotFoundError
        Naming the file and the folder when it is not there.
    """
    path = models_dir() / name
    if not path.is_file():
        raise FileNotFoundError(f"no data file {name!r} in {path.parent}")
    return path
