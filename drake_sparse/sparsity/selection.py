"""Reweighted, polished, exact: the smallest certified actuator set.

:func:`select_actuators` is the whole sparsity stage for one
specification: the reweighted l1 design
(:func:`~drake_sparse.sparsity.reweighting.design_sparse_actuators`), its polish
(:func:`~drake_sparse.sparsity.reweighting.polish_design`) and, where
``nu <= 10``, the exact minimum (:mod:`drake_sparse.sparsity.subset_search`,
seeded
with the polish's solves and the polished set as known feasible). When the
exact minimum is smaller than the polished set, its sets are designed
(equal weights) and certified in order of margin, and the first that
certifies is used; the report says which was used and why.
"""

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from drake_sparse.common.errors import (
    CertificationError,
    InfeasibleSpecificationError,
    SolverFailureError,
)
from drake_sparse.common.spec import DesignSpec
from drake_sparse.model.lpv import AffineLpvModel
from drake_sparse.sparsity.minimum import design_on_set
from drake_sparse.sparsity.polish import polish_design
from drake_sparse.sparsity.reweighting import design_sparse_actuators
from drake_sparse.sparsity.subset_search import (
    MAX_EXHAUSTIVE_ACTUATORS,
    configured_solver,
    search_subsets,
)

__all__ = ["Selection", "select_actuators"]


@dataclass
class Selection:
    """The outcome of :func:`select_actuators`.

    Attributes
    ----------
    design : SparseDesign
        The design used (certified).
    reweighted, polished : list of int
        The reweighted and the polished sets.
    exact_cardinality : int or None
        The exact minimum (None: not searched, or no set decided).
    exact_sets : list of list of int
        The exact minimum sets, most margin first.
    exact_conclusive : bool or None
        False when a numerical failure leaves a smaller set possible.
    used : str
        ``"reweighted"``, ``"polished"`` or ``"exact"``.
    note : str
        Why a smaller set was not used, if one was found; else empty.
    num_solves : int
        LMI solves of the polish, the exact search and the exact designs
        (the reweighting's are in ``design.solver_stats``).
    reweight_stop : str
        The reweighting's stop reason.
    times : dict
        Seconds spent in ``reweight``, ``polish`` and ``exact``.
    table : SubsetTable or None
        The exact search's table, when it ran here (a relaxation for the
        search of a harder specification, e.g. the LPV model's).
    """

    design: object
    reweighted: list[int]
    polished: list[int]
    exact_cardinality: int | None = None
    exact_sets: list[list[int]] = field(default_factory=list)
    exact_conclusive: bool | None = None
    used: str = "reweighted"
    note: str = ""
    num_solves: int = 0
    reweight_stop: str = ""
    times: dict = field(default_factory=dict)
    table: object = None

    def to_dict(self) -> dict[str, Any]:
        """The report without the design (plain data)."""
        return {k: getattr(self, k) for k in (
            "reweighted", "polished", "exact_cardinality", "exact_sets",
            "exact_conclusive", "used", "note", "num_solves",
            "reweight_stop", "times")}


def select_actuators(
    model: AffineLpvModel,
    spec: DesignSpec | None = None,
    *,
    reweighting: dict[str, Any] | None = None,
    exact: bool | dict[str, Any] = True,
    polish: bool = True,
    executor: Any = None,
    progress: Callable[[str], Any] | None = None,
    relaxation: tuple[AffineLpvModel, Any] | None = None,
    **fields: Any,
) -> Selection:
    """The smallest certified actuator set for one specification.

    Parameters
    ----------
    model : AffineLpvModel
        The plant with all candidate actuators.
    spec : DesignSpec, optional
        The specification: the reweighting's (all of it), the polish's
        certificate samples and seed, and the exact search's norm,
        ``gamma0``, ``gamma_ub``, ``scheduled`` and solver. Its ``solver``
        None or ``"default"``: the project's default,
        :func:`~drake_sparse.sparsity.subset_search.default_solver`.
    **fields
        Overrides of ``spec``'s fields (``norm``, ``gamma0``, ``gamma_ub``,
        ``scheduled``, ``solver``, ``num_samples``, ``seed``, ...): without
        ``spec``, a spec is built from them and the defaults, with
        ``solver`` None (the project's default) unless given.
    reweighting : dict, optional
        More overrides (``eps``, ``max_iterations``, ``tol``,
        ``prune_threshold``, ...), as before the spec existed.
    exact : bool or dict, optional
        True: search the exact minimum here (when ``nu <= 10``); False:
        skip it; a dict ``{"cardinality", "sets", "conclusive"}``: a
        minimum found elsewhere (e.g. one search for a whole sweep).
    polish : bool, optional
        Run :func:`~drake_sparse.sparsity.reweighting.polish_design` (a sweep
        that
        has the exact minimum already may skip it: ``polished`` is then the
        reweighted set).
    num_samples, seed : int, optional
        Certificate samples and seed.
    executor : Executor, optional
        For the exact search's levels.
    progress : callable or None, optional
        One line per step.
    relaxation : (AffineLpvModel, SubsetTable), optional
        For the exact search
        (:func:`~drake_sparse.sparsity.subset_search.search_subsets`): e.g. the
        LTI
        model and its selection's ``table``, whose infeasible sets are
        infeasible for the LPV model too and are not solved again.

    Returns
    -------
    Selection

    Raises
    ------
    InfeasibleSpecificationError, SolverFailureError, CertificationError
        From the reweighted design (nothing to select from).
    """
    say = progress if progress is not None else (lambda _line: None)
    if spec is None:
        fields.setdefault("solver", None)
        spec = DesignSpec()
    spec = spec.replace(**fields, **(reweighting or {}))
    spec = spec.replace(solver=configured_solver(spec.solver))
    # DesignSpec.rate_bounds (by parameter name) on the model.
    model = spec.model_with_rate_bounds(model)
    norm, gamma0, gamma_ub = spec.norm, spec.gamma0, spec.gamma_ub
    scheduled, solver = spec.scheduled, spec.solver
    # The exact sets' solves take the same specification (not the
    # reweighting's knobs).
    failures = spec.failure_spec()
    lmi: dict[str, Any] = dict(norm=norm, gamma0=gamma0, gamma_ub=gamma_ub,
               scheduled=scheduled, solver=solver, failures=failures)
    cert: dict[str, Any] = dict(num_samples=spec.num_samples, seed=spec.seed)
    t0 = time.perf_counter()
    # The reweighting alone: the polish and the exact search are the
    # selection's own (seeded from one search for a whole sweep).
    design = design_sparse_actuators(
        model, spec.replace(polish=False, exact=False), progress=progress)
    # (A passive design's failures carry the Lyapunov matrices the
    # reweighting held fixed, drake_sparse.lmi.passive: the same here.)
    failures = design.failures
    lmi["failures"] = failures
    t1 = time.perf_counter()
    if polish:
        used, report = polish_design(design, progress=progress, **cert)
    else:
        used, report = design, {"changed": False, "num_solves": 0,
                                "tried": []}
    t2 = time.perf_counter()
    sel = Selection(
        design=used, reweighted=list(design.actuators),
        polished=list(used.actuators),
        used="polished" if report["changed"] else "reweighted",
        num_solves=report["num_solves"],
        reweight_stop=design.solver_stats["stop_reason"],
        times={"reweight": t1 - t0, "polish": t2 - t1, "exact": 0.0})
    if exact is True and model.nu <= MAX_EXHAUSTIVE_ACTUATORS:
        table = search_subsets(
            model, norm=norm, gamma_ub=gamma_ub, threshold=gamma0,
            scheduled=scheduled, solver=solver,
            known_feasible=[(used.actuators, gamma0)],
            prior=report["tried"], relaxation=relaxation,
            executor=executor, progress=progress, failures=failures)
        res = table.minimum(gamma0)
        sel.num_solves += table.num_solves
        sel.table = table
        exact = {"cardinality": res.cardinality, "sets": res.sets,
                 "conclusive": res.conclusive}
    if isinstance(exact, dict):
        sel.exact_cardinality = exact["cardinality"]
        sel.exact_sets = [list(s) for s in exact["sets"]]
        sel.exact_conclusive = bool(exact["conclusive"])
        card = exact["cardinality"]
        if card is not None and card < len(used.actuators):
            for s in sel.exact_sets:
                if s == report.get("failed_set"):
                    # The polish's re-solve on this very set just failed.
                    sel.note = f"exact set {s}: its design failed (polish)"
                    continue
                sel.num_solves += 1
                try:
                    sel.design = design_on_set(model, s, lmi, **cert)
                except (InfeasibleSpecificationError, SolverFailureError,
                        CertificationError) as e:
                    sel.note = (f"exact set {s}: its design failed "
                                f"({type(e).__name__})")
                    say(f"[exact] {sel.note}")
                    continue
                sel.used, sel.note = "exact", ""
                say(f"[exact] using the exact minimum {s} (polished "
                    f"{sel.polished})")
                break
    sel.times["exact"] = time.perf_counter() - t2
    return sel
