"""Exact minimum actuator sets (pruned top-down search) and greedy removal.

Feasibility of an actuator set S at ``gamma0`` (for a fixed norm,
``gamma_ub`` and scheduling) is decided from one number: ``g(S)``, the
smallest achievable ``gamma0`` with only the actuators in S
(:func:`drake_sparse.lmi.synthesis.minimum_gamma0`, one solve per set). S is
feasible at ``gamma0`` when ``gamma0 > g(S) (1 + FEASIBILITY_MARGIN)``,
the rule :func:`~drake_sparse.lmi.synthesis.solve_sparse_lmi` uses to call a
specification infeasible. ``g`` is monotone: removing an actuator (its row
of ``W`` forced to zero) can only raise it. So

- every subset of an infeasible set is infeasible: the search from the
  full set downwards (:func:`search_subsets`) solves for a set only when
  none of its tested supersets is infeasible at the largest ``gamma0`` of
  interest, which skips most sets;
- every superset of a feasible set is feasible: sets known feasible
  (a certified design's set, passed as ``known_feasible``) and their
  supersets need no solve, and a set whose solve failed numerically is
  resolved from either side when it can be.

A relaxation also bounds ``g`` from below: the model frozen at a point
of its box (the LTI wing is the LPV wing at ``rho = 0``) has a subset of
its LMIs, so ``g_relaxed(S) <= g(S)``, and so has a larger ``gamma_ub``.
A set the relaxed problem's search finds infeasible at ``gamma0`` is
infeasible here too (``relaxation=`` of :func:`search_subsets`), and its
solve is skipped: the study's LPV searches start from the LTI ones.

One search answers every ``gamma0`` up to its threshold
(:meth:`SubsetTable.minimum`), which is what a sweep over ``gamma0``
needs. A solve that fails numerically leaves its set unknown; a minimum
that such a set could change is reported as not conclusive.
"""

import dataclasses
import itertools
import math
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Self

import numpy as np

from drake_sparse.common.errors import (
    InfeasibleSpecificationError,
    InvalidArgumentError,
    SolverFailureError,
)
from drake_sparse.common.executor import Executor
from drake_sparse.common.spec import FailureSpec
from drake_sparse.lmi.gamma0 import minimum_gamma0
from drake_sparse.model.lpv import AffineLpvModel
from drake_sparse.model.relaxation import is_relaxation

__all__ = [
    "FEASIBILITY_MARGIN",
    "MAX_EXHAUSTIVE_ACTUATORS",
    "MinimumResult",
    "SubsetTable",
    "configured_solver",
    "default_solver",
    "search_subsets",
]

#: Relative margin of the feasibility rule (as in solve_sparse_lmi).
FEASIBILITY_MARGIN = 1e-3

#: Largest number of candidate actuators the exact search accepts
#: (2**10 = 1024 sets at most).
MAX_EXHAUSTIVE_ACTUATORS = 10


def default_solver() -> str:
    """The project's default SDP solver, decided in one place.

    ``drake_sparse.lmi.synthesis.DEFAULT_SOLVER`` when the synthesis module
    defines it, else the default of
    :func:`~drake_sparse.lmi.synthesis.solve_sparse_lmi`'s ``solver``: a
    configuration that says ``"default"`` (the study's, the sweep's)
    follows it.

    Returns
    -------
    str
    """
    import inspect

    from drake_sparse.lmi import synthesis

    name = getattr(synthesis, "DEFAULT_SOLVER", None)
    if name:
        return str(name)
    sig = inspect.signature(synthesis.solve_sparse_lmi)
    return str(sig.parameters["solver"].default)


def configured_solver(name: str | None) -> str:
    """The solver a configuration names: ``name``, or
    :func:`default_solver` for None or ``"default"`` (what the synthesis
    functions take; :func:`drake_sparse.lmi.formulations.resolve_solver` then
    turns their ``"auto"`` into a formulation's and norm's solver).

    Examples
    --------
    >>> configured_solver("scs"), configured_solver("default") == (
    ...     default_solver())
    ('scs', True)
    """
    return default_solver() if name in (None, "default") else name




def _members(mask):
    return [i for i in range(mask.bit_length()) if mask >> i & 1]


def _mask(subset):
    m = 0
    for i in subset:
        m |= 1 << int(i)
    return m


@dataclass
class MinimumResult:
    """The minimum-cardinality feasible actuator sets at one ``gamma0``.

    Attributes
    ----------
    gamma0 : float
        The performance bound asked for.
    cardinality : int or None
        The minimum number of actuators (None: no set is known feasible).
    sets : list of list of int
        The feasible sets of that cardinality (0-based, sorted), the one
        with the smallest ``g(S)`` (the most margin) first.
    conclusive : bool
        False when a set with at most ``cardinality`` actuators is unknown
        (its solve failed numerically and neither a feasible subset nor an
        infeasible superset decides it): a smaller or another minimum set
        may exist.
    unknown : list of list of int
        Those undecided sets.
    min_gamma0 : list of float
        ``g(S)`` of each of ``sets`` (an upper bound where only implied).
    """

    gamma0: float
    cardinality: int | None
    sets: list[list[int]]
    conclusive: bool
    unknown: list[list[int]] = field(default_factory=list)
    min_gamma0: list[float] = field(default_factory=list)


@dataclass
class SubsetTable:
    """``g(S)`` of the actuator sets a :func:`search_subsets` tested.

    Attributes
    ----------
    nu : int
        Candidate actuators.
    threshold : float
        The search decided every set's feasibility for all ``gamma0`` up to
        this value (sets skipped have a tested superset with ``g`` at or
        above it).
    values : dict
        Tested set (a tuple of 0-based actuators) -> ``g(S)``; ``inf``
        when ``gamma_ub`` admits no design with S, NaN when the solve
        failed numerically.
    known_feasible : list of tuple
        ``(set, gamma0)`` pairs known feasible without a solve here.
    num_solves : int
        Solves made by the search (``prior`` values not counted).
    num_skipped : int
        Sets never solved, because an infeasible superset or a feasible
        subset decided them.
    wall_time : float
        Seconds.
    spec : dict
        ``norm``, ``gamma_ub``, ``scheduled`` and ``solver`` of the search.
    relaxed : SubsetTable or None
        The table of a relaxation (:func:`is_relaxation`), whose lower
        bounds on ``g`` hold here too.
    stopped_at : int or None
        The level (set size) at which the search stopped on its time
        budget, its sets and the smaller ones left untested (their
        feasibility is then unknown unless a tested set decides it); None
        when it ran to the end.
    """

    nu: int
    threshold: float
    values: dict
    known_feasible: list = field(default_factory=list)
    num_solves: int = 0
    num_skipped: int = 0
    wall_time: float = 0.0
    spec: dict = field(default_factory=dict)
    relaxed: "SubsetTable | None" = None
    stopped_at: int | None = None

    def to_dict(self) -> dict[str, Any]:
        """Plain data (JSON, or an executor task); :meth:`from_dict`
        inverts it."""
        return {
            "nu": self.nu, "threshold": self.threshold,
            "values": [[list(s), float(v)] for s, v in self.values.items()],
            "known_feasible": [[list(s), float(g)]
                               for s, g in self.known_feasible],
            "num_solves": self.num_solves, "num_skipped": self.num_skipped,
            "wall_time": self.wall_time, "spec": dict(self.spec),
            "relaxed": (None if self.relaxed is None
                        else self.relaxed.to_dict()),
            "stopped_at": self.stopped_at,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Self:
        """The table of :meth:`to_dict`."""
        return cls(
            nu=int(d["nu"]), threshold=float(d["threshold"]),
            values={tuple(int(i) for i in s): float(v)
                    for s, v in d["values"]},
            known_feasible=[(tuple(int(i) for i in s), float(g))
                            for s, g in d.get("known_feasible", ())],
            num_solves=int(d.get("num_solves", 0)),
            num_skipped=int(d.get("num_skipped", 0)),
            wall_time=float(d.get("wall_time", 0.0)),
            spec=dict(d.get("spec", {})),
            relaxed=(None if d.get("relaxed") is None
                     else cls.from_dict(d["relaxed"])),
            stopped_at=(None if d.get("stopped_at") is None
                        else int(d["stopped_at"])),
        )

    def _masks(self):
        return {_mask(s): v for s, v in self.values.items()}

    def bounds(self, subset: Iterable[int],
               _masks: Mapping[int, float] | None = None,
               ) -> tuple[float, float]:
        """Lower and upper bounds on ``g(subset)`` from the tested sets.

        The lower bound is the largest ``g`` of a tested superset, the
        upper bound the smallest ``g`` of a tested subset (monotonicity);
        ``(nan, nan)`` bounds become ``(0, inf)``. A :attr:`relaxed`
        table's lower bound is one here too (its upper bound is not).
        """
        masks = self._masks() if _masks is None else _masks
        m = _mask(subset)
        lo, hi = 0.0, math.inf
        if self.relaxed is not None:
            lo = self.relaxed.bounds(subset)[0]
        for s, v in masks.items():
            if math.isnan(v):
                continue
            if s & m == m:
                lo = max(lo, v)
            if s & m == s:
                hi = min(hi, v)
        return lo, hi

    def status(self, subset: Iterable[int], gamma0: float,
               _masks: Mapping[int, float] | None = None) -> str:
        """``"feasible"``, ``"infeasible"`` or ``"unknown"`` at gamma0."""
        m = _mask(subset)
        for s, g in self.known_feasible:
            if _mask(s) & m == _mask(s) and gamma0 >= g:
                return "feasible"
        lo, hi = self.bounds(subset, _masks)
        if hi * (1 + FEASIBILITY_MARGIN) < gamma0:
            return "feasible"
        if lo * (1 + FEASIBILITY_MARGIN) >= gamma0:
            return "infeasible"
        return "unknown"

    def minimum(self, gamma0: float) -> MinimumResult:
        """The minimum-cardinality feasible sets at ``gamma0``.

        Parameters
        ----------
        gamma0 : float
            At most :attr:`threshold` (beyond it the skipped sets are not
            decided).

        Returns
        -------
        MinimumResult
        """
        if gamma0 > self.threshold * (1 + 1e-12):
            raise InvalidArgumentError(
                f"gamma0 = {gamma0:g} is above the search threshold "
                f"{self.threshold:g}; search again with a larger threshold"
            )
        masks = self._masks()
        best, unknown = None, []
        for k in range(self.nu + 1):
            feas = []
            for subset in itertools.combinations(range(self.nu), k):
                st = self.status(subset, gamma0, masks)
                if st == "feasible":
                    feas.append(list(subset))
                elif st == "unknown":
                    unknown.append(list(subset))
            if feas:
                best = (k, feas)
                break
        if best is None:
            return MinimumResult(gamma0, None, [], not unknown, unknown)
        k, feas = best
        ub = [self.bounds(s, masks)[1] for s in feas]
        order = sorted(range(len(feas)), key=lambda j: (ub[j], feas[j]))
        return MinimumResult(
            gamma0=float(gamma0),
            cardinality=k,
            sets=[feas[j] for j in order],
            conclusive=not unknown,
            unknown=unknown,
            min_gamma0=[float(ub[j]) for j in order],
        )


def _check_relaxation(relaxation, model, norm, gamma_ub):
    """The relaxed table of ``relaxation = (relaxed_model, table)``, or a
    ValueError saying why it is not one."""
    relaxed_model, table = relaxation
    if not isinstance(table, SubsetTable):
        table = SubsetTable.from_dict(table)
    if not isinstance(relaxed_model, AffineLpvModel):
        relaxed_model = AffineLpvModel.from_dict(relaxed_model)
    spec = table.spec
    why = None
    if table.nu != model.nu:
        why = f"it has {table.nu} actuators, the model {model.nu}"
    elif spec.get("norm") != norm:
        why = f"its norm is {spec.get('norm')!r}, not {norm!r}"
    elif not float(spec.get("gamma_ub", -math.inf)) >= float(gamma_ub):
        why = (f"its gamma_ub {float(spec.get('gamma_ub', math.nan)):g} is "
               f"below {gamma_ub:g}")
    if why is None and not is_relaxation(relaxed_model, model):
        why = "its model is not this model frozen at a vertex of the box"
    if why is not None:
        raise InvalidArgumentError(
            f"relaxation: not a relaxation of this search: "
                         f"{why}")
    return table


def subset_min_gamma0(task: Mapping[str, Any]) -> dict[str, Any]:
    """``g(S)`` for one set: an executor task on plain data.

    Parameters
    ----------
    task : dict
        ``model`` (:meth:`AffineLpvModel.to_dict`), ``norm``, ``gamma_ub``,
        ``scheduled``, ``solver``, ``actuators``, optionally ``failures``
        (:meth:`FailureSpec.to_dict`: the tolerant minimum).

    Returns
    -------
    dict
        ``value`` (inf: infeasible for every gamma0; NaN: numerical
        failure), ``error`` (the message, or None) and ``time`` [s].
    """
    model = task["model"]
    if not isinstance(model, AffineLpvModel):
        model = AffineLpvModel.from_dict(model)
    failures = task.get("failures")
    if failures is not None:
        failures = FailureSpec.from_dict(failures)
        if task.get("lyapunov") is not None:
            # The passive problem's fixed Lyapunov matrices
            # (drake_sparse.lmi.passive), not part of the spec's dict.
            failures = dataclasses.replace(failures, lyapunov={
                tuple(f): np.asarray(X, dtype=float)
                for f, X in task["lyapunov"]})
    t0 = time.perf_counter()
    error = None
    try:
        value = minimum_gamma0(
            model, norm=task["norm"], gamma_ub=task["gamma_ub"],
            actuators=list(task["actuators"]), scheduled=task["scheduled"],
            solver=task["solver"], failures=failures,
        )
    except InfeasibleSpecificationError as e:
        value, error = math.inf, str(e)
    except SolverFailureError as e:
        value, error = math.nan, str(e)
    return {"value": float(value), "error": error,
            "time": time.perf_counter() - t0}


def search_subsets(
    model: AffineLpvModel,
    *,
    norm: str,
    gamma_ub: float,
    threshold: float,
    scheduled: bool = True,
    solver: str | None = None,
    known_feasible: Iterable[tuple[Sequence[int], float]] = (),
    prior: Iterable[tuple[Sequence[int], float]] = (),
    relaxation: tuple[AffineLpvModel | Mapping[str, Any],
                      SubsetTable | Mapping[str, Any]] | None = None,
    executor: Executor | None = None,
    progress: Callable[[str], Any] | None = None,
    failures: FailureSpec | None = None,
    time_budget: float = math.inf,
) -> SubsetTable:
    """Pruned top-down search for ``g(S)`` over the actuator sets.

    Level by level from the full set down to the empty set, solves for
    ``g(S)`` only for the sets S whose feasibility at some
    ``gamma0 <= threshold`` is still open: no tested superset has
    ``g >= threshold`` (every subset of an infeasible set is infeasible)
    and no known-feasible set is inside S at ``threshold`` (every superset
    of a feasible set is feasible). The sets of one level are independent
    tasks for ``executor``.

    Parameters
    ----------
    model : AffineLpvModel
        The plant with all candidate actuators (``nu <= 10``).
    norm : {"hinf", "h2"}
        The performance norm.
    gamma_ub : float
        Upper bound on every gamma_i (``inf`` for none).
    threshold : float
        The largest ``gamma0`` the answers are wanted for.
    scheduled : bool, optional
        Scheduled ``W(rho)`` or a constant ``W``.
    solver : str, optional
        Drake SDP solver name (default: :func:`default_solver`).
    known_feasible : sequence of (sequence of int, float), optional
        Sets known feasible at a ``gamma0`` (e.g. a certified design's set
        and its ``gamma0``).
    prior : sequence of (sequence of int, float), optional
        ``g(S)`` values already computed (e.g. by a polish); not solved
        again.
    relaxation : (AffineLpvModel, SubsetTable), optional
        A relaxed model (this one frozen at a vertex of its box,
        :func:`is_relaxation`) and the table of its search with the same
        norm and a ``gamma_ub`` at least as large: its lower bounds on
        ``g`` hold here, so a set it finds infeasible is not solved
        (ValueError when it is no relaxation).
    executor : Executor, optional
        Default: serial.
    progress : callable or None, optional
        One line per level.
    failures : FailureSpec, optional
        Search the fault-tolerant minimum: ``g(S)`` the smallest healthy
        ``gamma0`` while every failure of up to ``failures.k`` of S meets
        ``gamma0_failed`` (monotone too: :mod:`drake_sparse.lmi.failures`);
        sets of at most ``k`` actuators count as infeasible (inf) without
        a solve (a tolerant design keeps ``k + 1``).
    time_budget : float, optional
        Seconds: no level is started after the search has run this long
        (default no limit); the table then says where it stopped
        (:attr:`SubsetTable.stopped_at`) and its minimum is not
        conclusive where the untested sets could change it.

    Returns
    -------
    SubsetTable

    Raises
    ------
    ValueError
        When ``model.nu > 10`` or for invalid arguments.
    """
    from drake_sparse.common.executor import make_executor

    if not isinstance(model, AffineLpvModel):
        raise InvalidArgumentError(
            f"model must be an AffineLpvModel, got {type(model).__name__}"
        )
    nu = model.nu
    if nu > MAX_EXHAUSTIVE_ACTUATORS:
        raise InvalidArgumentError(
            f"the exact search refuses nu = {nu} > "
            f"{MAX_EXHAUSTIVE_ACTUATORS} candidate actuators (2**nu = "
            f"{2**nu} sets); use greedy_elimination or the reweighting"
        )
    threshold = float(threshold)
    if not (math.isfinite(threshold) and threshold > 0):
        raise InvalidArgumentError(
            f"threshold must be positive, got {threshold}"
        )
    say = progress if progress is not None else (lambda _line: None)
    solver = configured_solver(solver)
    relaxed = (None if relaxation is None else _check_relaxation(
        relaxation, model, norm, gamma_ub))
    known = [(tuple(sorted(int(i) for i in s)), float(g))
             for s, g in known_feasible]
    table = SubsetTable(nu=nu, threshold=threshold, values={
        tuple(sorted(int(i) for i in s)): float(v) for s, v in prior},
        known_feasible=known, relaxed=relaxed,
        spec=dict(norm=norm, gamma_ub=float(gamma_ub),
                  scheduled=bool(scheduled), solver=solver))
    num_prior = len(table.values)
    own = executor is None
    ex = make_executor(workers=1) if executor is None else executor
    base = dict(model=model.to_dict(), norm=norm, gamma_ub=float(gamma_ub),
                scheduled=bool(scheduled), solver=solver,
                failures=None if failures is None else failures.to_dict(),
                lyapunov=None if failures is None or failures.lyapunov is None
                else [(list(f), np.asarray(X).tolist())
                      for f, X in failures.lyapunov.items()])
    if failures is not None:
        table.spec["failures"] = failures.to_dict()
        for k in range(min(failures.k, nu) + 1):
            for subset in itertools.combinations(range(nu), k):
                table.values.setdefault(subset, math.inf)
        num_prior = len(table.values)
    t0 = time.perf_counter()
    try:
        for k in range(nu, -1, -1):
            if time.perf_counter() - t0 > time_budget:
                table.stopped_at = k
                say(f"[exact] stopped before the sets of {k} actuators: "
                    f"the time budget of {time_budget:g} s is spent")
                break
            masks = table._masks()
            todo, skipped = [], 0
            for subset in itertools.combinations(range(nu), k):
                if subset in table.values:
                    continue
                st = table.status(subset, threshold, masks)
                if st == "unknown":
                    todo.append(subset)
                else:
                    skipped += 1
            table.num_skipped += skipped
            if not todo:
                say(f"[exact] {k} actuators: all {skipped} sets decided "
                    "without a solve")
                continue
            out = ex.map(subset_min_gamma0,
                         [dict(base, actuators=list(s)) for s in todo],
                         desc=f"exact search, {k} actuators",
                         progress=progress is not None)
            for subset, r in zip(todo, out, strict=True):
                table.values[subset] = r["value"]
            feas = sum(r["value"] * (1 + FEASIBILITY_MARGIN) < threshold
                       for r in out)
            fail = sum(math.isnan(r["value"]) for r in out)
            say(f"[exact] {k} actuators: {len(todo)} solved ({feas} feasible "
                f"at gamma0 {threshold:g}, {fail} failed), {skipped} decided "
                "without a solve")
    finally:
        if own:
            ex.close()
    table.num_solves = len(table.values) - num_prior
    table.wall_time = time.perf_counter() - t0
    return table
