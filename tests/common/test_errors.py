"""One error hierarchy: every error class in drake_sparse.common.errors,
derived from DrakeSparseError, and every ``raise`` in the package raising
one of them (or an OSError the file system gave)."""

import ast
import inspect
from pathlib import Path

import pytest

import drake_sparse
from drake_sparse.common import errors

PACKAGE = Path(drake_sparse.__file__).resolve().parent

# Raised as Python's own, on purpose, because a protocol asks for them:
# the file system's answers (FileNotFoundError, FileExistsError, OSError,
# ConnectionError for a Dask scheduler that does not answer), the
# supervisor's KeyboardInterrupt (Interrupted), a wrong keyword of a call
# (TypeError, as Python reports it), argparse's ArgumentTypeError, PEP
# 562's AttributeError, CVXOPT's ArithmeticError for a singular KKT
# system, and a bare ValueError raised inside the try that rewords it.
PYTHON_OWN = {"FileNotFoundError", "FileExistsError", "OSError",
              "ConnectionError", "Interrupted", "TypeError",
              "ArgumentTypeError", "AttributeError", "ArithmeticError",
              "ValueError"}


def _classes():
    return [c for _, c in inspect.getmembers(errors, inspect.isclass)
            if c.__module__ == errors.__name__]


def test_every_error_derives_from_the_base_and_a_builtin():
    for cls in _classes():
        assert issubclass(cls, errors.DrakeSparseError), cls
        if cls is errors.DrakeSparseError:
            continue
        # A caller that does not know this package still catches it.
        assert issubclass(cls, ValueError | RuntimeError | NotImplementedError)
        assert cls.__doc__, cls
    assert set(errors.__all__) == {c.__name__ for c in _classes()}


def test_no_error_class_is_defined_elsewhere():
    offenders = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if path == Path(errors.__file__).resolve():
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef) and any(
                getattr(b, "id", getattr(b, "attr", "")).endswith(
                    ("Error", "Exception"))
                for b in node.bases
            ):
                offenders.append(f"{path.relative_to(PACKAGE)}: {node.name}")
    assert offenders == []


def test_every_raise_is_one_of_ours():
    ours = {c.__name__ for c in _classes()}
    offenders = []
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, ast.Raise) or node.exc is None:
                continue
            exc = node.exc.func if isinstance(node.exc, ast.Call) else (
                node.exc)
            name = getattr(exc, "id", getattr(exc, "attr", None))
            if name is None or not name[0].isupper():
                continue  # re-raising a caught error (raise e)
            if name == "ValueError" and isinstance(node.exc, ast.Call):
                offenders.append(  # a ValueError with a message: ours
                    f"{path.relative_to(PACKAGE)}:{node.lineno}: {name}")
            elif name not in ours | PYTHON_OWN:
                offenders.append(
                    f"{path.relative_to(PACKAGE)}:{node.lineno}: {name}")
    assert offenders == []


@pytest.mark.parametrize("name", sorted(errors.__all__))
def test_every_error_is_public_at_the_top_level(name):
    assert getattr(drake_sparse, name) is getattr(errors, name)
