"""Baselines for the reweighted actuator sets: exact minimum and greedy.

:func:`exhaustive_minimum_set` is the exact minimum-cardinality feasible
set (``nu <= 10``), by the pruned top-down search of
:mod:`drake_sparse.sparsity.subset_search` (LTI and LPV models alike);
:func:`greedy_elimination` drops, one at a time, the actuator with the
smallest ``gamma_i`` whose removal keeps the problem feasible; and
:func:`compare_with_baselines` says how a reweighted design's set compares.

A subset whose solve fails numerically is neither feasible nor infeasible.
When such a set could change the answer, the baseline is not conclusive
and the comparison's verdict is ``"inconclusive"``, never ``"same set"``.
"""

import math
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from pydrake.solvers import SolverOptions

from drake_sparse.common.errors import (
    InfeasibleSpecificationError,
    InvalidArgumentError,
    SolverFailureError,
)
from drake_sparse.common.executor import Executor
from drake_sparse.design.sparse_design import SparseDesign
from drake_sparse.lmi.synthesis import solve_sparse_lmi
from drake_sparse.model.lpv import AffineLpvModel
from drake_sparse.sparsity.subset_search import (
    MAX_EXHAUSTIVE_ACTUATORS,
    search_subsets,
)

__all__ = [
    "BaselineResult",
    "compare_with_baselines",
    "exhaustive_minimum_set",
    "greedy_elimination",
]


@dataclass
class BaselineResult:
    """The actuator set found by a baseline search.

    Attributes
    ----------
    method : str
        ``"exhaustive"`` or ``"greedy"``.
    actuators : list of int
        The set found (0-based, sorted): for ``"exhaustive"`` the minimum
        set with the most margin (smallest minimum ``gamma0``).
    cardinality : int
        ``len(actuators)``.
    minimum_sets : list of list of int
        Exhaustive: every feasible set of that cardinality; greedy:
        ``[actuators]``.
    num_solves : int
        LMI solves made.
    wall_time : float
        Seconds.
    solver_failures : list of list of int
        Sets whose solve failed numerically.
    removal_order : list of int
        Greedy: the actuators in the order they were dropped.
    conclusive : bool
        False when a numerical failure could change the answer
        (exhaustive: an undecided set with at most ``cardinality``
        actuators; greedy: any failed removal).
    num_skipped : int
        Exhaustive: sets decided without a solve (monotonicity).
    min_gamma0 : list of float
        Exhaustive: the smallest achievable ``gamma0`` of each minimum set.
    """

    method: str
    actuators: list[int]
    cardinality: int
    minimum_sets: list[list[int]]
    num_solves: int
    wall_time: float
    solver_failures: list[list[int]] = field(default_factory=list)
    removal_order: list[int] = field(default_factory=list)
    conclusive: bool = True
    num_skipped: int = 0
    min_gamma0: list[float] = field(default_factory=list)


def exhaustive_minimum_set(
    model: AffineLpvModel,
    *,
    norm: str,
    gamma0: float,
    gamma_ub: float,
    scheduled: bool = True,
    solver: str = "clarabel",
    known_feasible: Iterable[tuple[Sequence[int], float]] = (),
    executor: Executor | None = None,
    progress: Callable[[str], Any] | None = None,
) -> BaselineResult:
    """The exact minimum-cardinality feasible actuator set.

    Parameters
    ----------
    model : AffineLpvModel
        LTI or LPV, ``nu <= 10``.
    norm, gamma0, gamma_ub, scheduled, solver
        As :func:`~drake_sparse.sparsity.reweighting.design_sparse_actuators`.
    known_feasible : sequence of (sequence of int, float), optional
        Sets known feasible and their ``gamma0`` (their supersets need no
        solve), e.g. ``[(design.actuators, design.gamma0)]``.
    executor : Executor, optional
        Runs the sets of each level in parallel (default serial).
    progress : callable or None, optional
        One line per level (default silent).

    Returns
    -------
    BaselineResult

    Raises
    ------
    ValueError
        When ``model.nu > 10``, for invalid arguments, or when no set is
        feasible (not even all actuators) and no failure leaves it open.
    """
    t0 = time.perf_counter()
    table = search_subsets(
        model, norm=norm, gamma_ub=gamma_ub, threshold=gamma0,
        scheduled=scheduled, solver=solver, known_feasible=known_feasible,
        executor=executor, progress=progress,
    )
    res = table.minimum(gamma0)
    failures = [list(s) for s, v in table.values.items() if math.isnan(v)]
    if res.cardinality is None and res.conclusive:
        raise InfeasibleSpecificationError(
            f"no actuator set is feasible for {norm} with gamma0 = "
            f"{gamma0:g}, gamma_ub = {gamma_ub:g} (not even all "
            f"actuators, minimum gamma0 "
            f"{table.values.get(tuple(range(model.nu)), math.nan):.6g})",
            bound="gamma0", requested=gamma0,
        )
    best = res.sets[0] if res.sets else []
    return BaselineResult(
        method="exhaustive", actuators=list(best),
        cardinality=len(best) if res.sets else -1,
        minimum_sets=res.sets, num_solves=table.num_solves,
        wall_time=time.perf_counter() - t0, solver_failures=failures,
        conclusive=res.conclusive, num_skipped=table.num_skipped,
        min_gamma0=res.min_gamma0,
    )


def _feasible(model, subset, kw, failures):
    """The LmiSolution for `subset`, or None when it is not feasible."""
    try:
        return solve_sparse_lmi(model, actuators=list(subset), **kw)
    except InfeasibleSpecificationError:
        return None
    except SolverFailureError:
        failures.append(list(subset))
        return None


def greedy_elimination(
    model: AffineLpvModel,
    *,
    norm: str,
    gamma0: float,
    gamma_ub: float,
    scheduled: bool = True,
    solver: str = "clarabel",
    solver_options: Mapping[str, Any] | SolverOptions | None = None,
    progress: Callable[[str], Any] | None = None,
) -> BaselineResult:
    """Backward greedy actuator elimination.

    Starting from all actuators, solve with equal weights; try removing the
    actuators in increasing order of ``gamma_i`` and drop the first whose
    removal keeps the problem feasible; repeat until no single removal is
    feasible. A removal whose solve fails numerically is not made, and the
    result is then not conclusive.

    Parameters
    ----------
    model, norm, gamma0, gamma_ub, scheduled, solver, solver_options
        As :func:`~drake_sparse.sparsity.reweighting.design_sparse_actuators`.
    progress : callable or None, optional
        Called with one line per removal (default silent).

    Returns
    -------
    BaselineResult

    Raises
    ------
    InfeasibleSpecificationError
        When the specification is infeasible with all actuators.
    ValueError
        For invalid arguments.
    """
    say = progress if progress is not None else (lambda _line: None)
    kw: dict[str, Any] = dict(norm=norm, gamma0=gamma0, gamma_ub=gamma_ub,
              scheduled=scheduled, solver=solver,
              solver_options=solver_options)
    t0 = time.perf_counter()
    failures: list[list[int]] = []
    current = list(range(model.nu))
    sol = solve_sparse_lmi(model, actuators=current, **kw)
    num = 1
    order = []
    while current:
        for i in sorted(current, key=lambda i: sol.gammas[i]):
            trial = [j for j in current if j != i]
            new = _feasible(model, trial, kw, failures)
            num += 1
            if new is not None:
                say(f"[greedy] dropped {i} (gamma_{i} = "
                    f"{sol.gammas[i]:.3g}); now {trial}")
                current, sol = trial, new
                order.append(i)
                break
        else:
            break
    return BaselineResult(
        method="greedy", actuators=current, cardinality=len(current),
        minimum_sets=[current], num_solves=num,
        wall_time=time.perf_counter() - t0, solver_failures=failures,
        removal_order=order, conclusive=not failures,
    )


def verdict_of(actuators: list[int], result: BaselineResult) -> str:
    if not result.conclusive:
        return "inconclusive"
    if result.method == "exhaustive" and actuators in result.minimum_sets:
        return "same set"
    if actuators == result.actuators:
        return "same set"
    if len(actuators) == result.cardinality:
        return "same cardinality"
    return "worse" if len(actuators) > result.cardinality else "better"


def compare_with_baselines(
    design: SparseDesign,
    *,
    baselines: Sequence[str] | None = None,
    solver: str | None = None,
    solver_options: Mapping[str, Any] | SolverOptions | None = None,
    executor: Executor | None = None,
    progress: Callable[[str], Any] | None = None,
) -> dict[str, Any]:
    """Compares a reweighted design's actuator set with the baselines.

    Parameters
    ----------
    design : SparseDesign
        The result of
        :func:`~drake_sparse.sparsity.reweighting.design_sparse_actuators`; the
        baselines use its model, norm, gamma0, gamma_ub and scheduling.
    baselines : sequence of {"exhaustive", "greedy"}, optional
        Default: both when ``nu <= 10``, else greedy only.
    solver : str, optional
        Default: the design's solver (``solver_stats["solver"]``), else
        ``"clarabel"``.
    solver_options : dict or SolverOptions, optional
        Passed to the greedy search's solves.
    executor : Executor, optional
        For the exhaustive search.
    progress : callable or None, optional
        Passed to the baselines.

    Returns
    -------
    dict
        ``{"reweighted": [...], name: {"actuators", "minimum_sets",
        "cardinality", "num_solves", "wall_time", "solver_failures",
        "conclusive", "verdict"}}`` where the verdict is ``"inconclusive"``
        (a numerical failure could change the baseline's answer),
        ``"same set"`` (the reweighted set is the baseline's, or one of the
        exhaustive minimum sets), ``"same cardinality"``, ``"worse"`` (more
        actuators) or ``"better"`` (fewer: possible against greedy).
    """
    if not isinstance(design, SparseDesign):
        raise InvalidArgumentError(
            f"design must be a SparseDesign, got {type(design).__name__}"
        )
    nu = design.model.nu
    if baselines is None:
        baselines = ("exhaustive", "greedy") if (
            nu <= MAX_EXHAUSTIVE_ACTUATORS) else ("greedy",)
    bad = [b for b in baselines if b not in ("exhaustive", "greedy")]
    if bad:
        raise InvalidArgumentError(
            "baselines must be among ['exhaustive', 'greedy'], got "
            f"{list(baselines)}"
        )
    if solver is None:
        solver = design.solver_stats.get("solver", "clarabel")
    spec: dict[str, Any] = dict(norm=design.norm, gamma0=design.gamma0,
                gamma_ub=design.gamma_ub, scheduled=design.scheduled,
                solver=solver, progress=progress)
    out: dict[str, Any] = {"reweighted": list(design.actuators)}
    for name in baselines:
        if name == "exhaustive":
            res = exhaustive_minimum_set(design.model, executor=executor,
                                         **spec)
        else:
            res = greedy_elimination(design.model,
                                     solver_options=solver_options, **spec)
        out[name] = {
            "actuators": res.actuators,
            "minimum_sets": res.minimum_sets,
            "cardinality": res.cardinality,
            "num_solves": res.num_solves,
            "wall_time": res.wall_time,
            "solver_failures": res.solver_failures,
            "conclusive": res.conclusive,
            "verdict": verdict_of(list(design.actuators), res),
        }
    return out
