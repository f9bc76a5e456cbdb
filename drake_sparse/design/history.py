"""One LMI solve of the reweighted l1 loop, as recorded in a design.

:class:`ReweightIteration` is the row of the ``history`` key of a design
file (:mod:`drake_sparse.design.sparse_design`): the weights alpha of the solve
(Candes,
Wakin and Boyd 2008), the resulting ``gamma_i``, the active set and the
solver's status.
"""

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Self

from drake_sparse.common.codec import decode, encode
from drake_sparse.common.errors import DesignFileError

__all__ = ["ReweightIteration"]

_STAGES = ("reweight", "final", "restore")


@dataclass
class ReweightIteration:
    """One LMI solve of the reweighted l1 loop.

    Attributes
    ----------
    iteration : int
        0-based count of the solve.
    weights : list of float
        The weights alpha used in this solve (length nu; 0 for actuators
        not in the problem).
    gammas : list of float
        The resulting gamma_i (length nu).
    objective : float
        ``sum_i alpha_i gamma_i`` at the solution.
    active_set : list of int
        ``"reweight"`` stage: actuators with ``gamma_i > prune_threshold``
        after this solve; ``"final"``/``"restore"``: the re-solve's
        actuators; empty for a failed solve.
    solve_time : float
        Wall time of the solve [s].
    status : str
        The solver's status, or ``"failed: <exception name>"`` for a solve
        that raised (its gammas and objective are NaN).
    stage : str
        ``"reweight"`` (reweighting loop), ``"final"`` (equal-weight
        re-solve on the pruned set) or ``"restore"`` (re-solve after putting
        back pruned actuators).
    """

    iteration: int
    weights: list[float]
    gammas: list[float]
    objective: float
    active_set: list[int]
    solve_time: float
    status: str
    stage: str = "reweight"

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return encode({
            "iteration": self.iteration,
            "stage": self.stage,
            "weights": [float(a) for a in self.weights],
            "gammas": [float(g) for g in self.gammas],
            "objective": float(self.objective),
            "active_set": [int(i) for i in self.active_set],
            "solve_time": float(self.solve_time),
            "status": str(self.status),
        })

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Self:
        """Inverse of :meth:`to_dict`."""
        if not isinstance(d, dict):
            raise DesignFileError(
                f"history entry must be an object, got {type(d).__name__}"
            )
        missing = [
            k for k in ("iteration", "weights", "gammas", "objective",
                        "active_set", "solve_time", "status")
            if k not in d
        ]
        if missing:
            raise DesignFileError(f"history entry is missing keys {missing}")
        d = decode(d)
        stage = d.get("stage", "reweight")
        if stage not in _STAGES:
            raise DesignFileError(
                f"history entry 'stage' must be one of {_STAGES}, got "
                f"{stage!r}"
            )
        try:
            return cls(
                iteration=int(d["iteration"]),
                weights=[float(a) for a in d["weights"]],
                gammas=[float(g) for g in d["gammas"]],
                objective=float(d["objective"]),
                active_set=[int(i) for i in d["active_set"]],
                solve_time=float(d["solve_time"]),
                status=str(d["status"]),
                stage=stage,
            )
        except (TypeError, ValueError) as e:
            raise DesignFileError(f"history entry is malformed: {e}") from None
