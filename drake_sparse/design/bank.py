"""The controller bank of a reconfiguring fault-tolerant design (issue 19).

A reconfiguring design (``FailureSpec.mode == "reconfigure"``) holds, next
to its healthy controller, one :class:`ScenarioController` per failure
scenario: its own Lyapunov matrix ``X_s`` and ``W_s(rho)``, with the rows
of the failed (and of the pruned) actuators exactly zero, so that
``K_s(rho) = W_s(rho) X_s^-1`` uses only the healthy actuators. All share
the design's per-actuator bounds ``gamma_i`` (the installed capacities).

:func:`bank_from_json` and :func:`bank_to_json` are the design file's
``"bank"`` key: a list of objects ``failed`` (the sorted failed actuators),
``X``, ``W``, ``Z`` (H2, else null), ``gain_coefficients`` (derived, as for
the healthy controller).
"""

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from drake_sparse.common.errors import DesignFileError, InvalidArgumentError
from drake_sparse.design.checks import as_array

__all__ = [
    "ScenarioController",
    "bank_from_json",
    "bank_to_json",
    "check_bank_numbers",
]

# As the healthy controller's checks (drake_sparse.design.checks): a file
# that was not edited meets them exactly.
_SYMMETRY_RTOL = 1e-9
_GAIN_RTOL = 1e-9


@dataclass
class ScenarioController:
    """The controller of one failure scenario of a bank.

    Attributes
    ----------
    failed : tuple of int
        The failed actuators (sorted, 0-based).
    X : numpy.ndarray, shape (nx, nx)
        Its constant Lyapunov matrix.
    W : numpy.ndarray, shape (1 + p, nu, nx) or (1, nu, nx)
        ``W_s(rho) = W_s0 + sum_j rho_j W_sj``; rows of the failed and the
        pruned actuators exactly zero.
    Z : numpy.ndarray or None
        Theorem 2's slack (H2 only).
    """

    failed: tuple[int, ...]
    X: np.ndarray
    W: np.ndarray
    Z: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.failed = tuple(sorted(int(i) for i in self.failed))
        self.X = np.asarray(self.X, dtype=float)
        self.W = np.asarray(self.W, dtype=float)
        if self.Z is not None:
            self.Z = np.asarray(self.Z, dtype=float)
        if self.W.ndim != 3 or self.X.shape != (self.W.shape[2],) * 2:
            raise InvalidArgumentError(
                f"bank controller {list(self.failed)}: X {self.X.shape} and "
                f"W {self.W.shape} do not fit (nx x nx, (1 + p) x nu x nx)"
            )

    def gain_coefficients(self) -> np.ndarray:
        """``[K_s0, ..., K_sp]``, ``K_sj = W_sj X_s^-1`` (zero rows of the
        failed actuators)."""
        K = np.stack([np.linalg.solve(self.X, Wj.T).T for Wj in self.W])
        K[:, list(self.failed), :] = 0.0
        return K

    def gain(self, rho: ArrayLike = ()) -> np.ndarray:
        """``K_s(rho)`` (rho not checked: :meth:`SparseDesign.scenario_gain`
        does)."""
        K = self.gain_coefficients()
        if K.shape[0] == 1:
            return K[0]
        return K[0] + np.tensordot(np.asarray(rho, dtype=float), K[1:],
                                   axes=1)

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of the design file's ``"bank"`` list."""
        return {
            "failed": list(self.failed),
            "X": self.X.tolist(),
            "W": self.W.tolist(),
            "Z": None if self.Z is None else self.Z.tolist(),
            "gain_coefficients": self.gain_coefficients().tolist(),
        }


def bank_to_json(bank: Sequence[ScenarioController] | None,
                 ) -> list[dict[str, Any]] | None:
    """The design file's ``"bank"`` value (None: no bank)."""
    return None if bank is None else [c.to_dict() for c in bank]


def bank_from_json(value: object, *, nx: int, nu: int, nz: int,
                   w_shape: tuple[int, ...], key: str = "bank",
                   ) -> list[ScenarioController] | None:
    """Reads the design file's ``"bank"`` value (shapes checked).

    Parameters
    ----------
    value : list or None
        As written by :func:`bank_to_json`.
    nx, nu, nz : int
        The model's sizes.
    w_shape : tuple of int
        The healthy controller's ``W`` shape (every entry's must equal it).
    key : str, optional
        The file's key (``"bank"``, or ``"scenario_lyapunov"``: a passive
        design's Lyapunov matrix per scenario, the same objects).

    Returns
    -------
    list of ScenarioController or None

    Raises
    ------
    DesignFileError
        Naming the entry and the key that is malformed.
    """
    if value is None:
        return None
    if not isinstance(value, list):
        raise DesignFileError(f"key {key!r}: must be a list or null")
    out = []
    for j, d in enumerate(value):
        where = f"key {key!r} entry {j}"
        if not isinstance(d, dict) or not {"failed", "X", "W"} <= set(d):
            raise DesignFileError(
                f"{where}: must be an object with 'failed', 'X', 'W'")
        failed = d["failed"]
        if not isinstance(failed, list) or not all(
                isinstance(i, int) and not isinstance(i, bool)
                and 0 <= i < nu for i in failed) or (
                failed != sorted(set(failed))):
            raise DesignFileError(
                f"{where}: 'failed' must be sorted distinct actuator "
                f"indices in 0..{nu - 1}")
        X = as_array(f"{key}[{j}].X", d["X"], (nx, nx))
        W = as_array(f"{key}[{j}].W", d["W"], w_shape)
        Z = d.get("Z")
        Z = None if Z is None else as_array(f"{key}[{j}].Z", Z, (nz, nz))
        out.append(ScenarioController(tuple(failed), X, W, Z))
    return out


def check_bank_numbers(bank: Sequence[ScenarioController] | None,
                       raw: object) -> None:
    """The cheap invariants of a loaded bank: each ``X_F`` symmetric (to
    1e-9 relative) and positive definite (Cholesky), its stored
    ``gain_coefficients`` equal to ``W_F X_F^-1`` (to 1e-9 of the largest).

    Raises
    ------
    DesignFileError
        Naming the entry.
    """
    if bank is None:
        return
    assert isinstance(raw, list)
    for j, (c, d) in enumerate(zip(bank, raw, strict=True)):
        where = f"key 'bank' entry {j} (failed {list(c.failed)})"
        X = c.X
        scale = float(np.max(np.abs(X))) if X.size else 0.0
        if float(np.max(np.abs(X - X.T), initial=0.0)) > (
                _SYMMETRY_RTOL * scale):
            raise DesignFileError(f"{where}: X is not symmetric")
        try:
            np.linalg.cholesky(0.5 * X + 0.5 * X.T)
        except np.linalg.LinAlgError:
            raise DesignFileError(
                f"{where}: X is not positive definite") from None
        if "gain_coefficients" in d:
            K = as_array(f"bank[{j}].gain_coefficients",
                         d["gain_coefficients"], c.W.shape)
            ref = c.gain_coefficients()
            big = max(float(np.max(np.abs(ref), initial=0.0)), 1e-300)
            if np.max(np.abs(K - ref), initial=0.0) > _GAIN_RTOL * big:
                raise DesignFileError(
                    f"{where}: gain_coefficients do not match W X^-1; the "
                    "file is corrupted or was edited")
