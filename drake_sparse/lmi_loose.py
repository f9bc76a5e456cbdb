"""Too loose a ``gamma0``: a design decided by the LMI margin.

Above some ``gamma0`` the optimal ``gamma_i`` fall to the LMI margin
``delta``, which then decides the design (or makes it fail): without
damping, the infimum (no actuation) is not attained.
:func:`refuse_loose` raises
:class:`~drake_sparse.lmi_errors.LooseSpecificationError` with the largest
meaningful ``gamma0``; :func:`drake_sparse.synthesis.solve_sparse_lmi`
calls it after a failure, or when a solution sits at the margin.
"""

import numpy as np

from drake_sparse.formulations import lmi_margin_eps, make_builder
from drake_sparse.gamma0_minimum import minimum_gamma0
from drake_sparse.lmi_args import _check_common
from drake_sparse.lmi_errors import (
    InfeasibleSpecificationError,
    LooseSpecificationError,
    SolverFailureError,
)

__all__ = ["margin", "margin_dominated", "refuse_loose"]


# A solution whose every gamma_i is within _LOOSE times the LMI margin is
# set by the margin, not by gamma0 (measured on the undamped LTI wing: at
# gamma0 = 1e4 (H-infinity) and 1e3 (H2) every gamma_i sits at 1 to 6 times
# delta = 2.5e-5). The largest meaningful gamma0 is the smallest one reached
# with every gamma_i <= _MEANINGFUL delta.
_LOOSE = 100.0
_MEANINGFUL = 1000.0


def margin(problem):
    """The largest margin ``delta`` of the problem's imposed LMIs."""
    return max((lmi.delta for lmi in problem.lmis if lmi.imposed),
               default=0.0)


def margin_dominated(att):
    """Whether the attempt's every gamma_i is within _LOOSE margins."""
    lay = att.problem.layout
    if att.v is None or not lay.ns or not att.ok:
        return False  # (a failed attempt's point is no evidence)
    return bool(np.max(att.v[lay.sgam]) <= _LOOSE * margin(att.problem))


def refuse_loose(model, spec, alpha, att):
    """Raises LooseSpecificationError when ``spec["gamma0"]`` is above the
    largest meaningful gamma0 and the attempt shows it (its gamma_i at the
    margin, or a margin inflated by gamma0); returns otherwise (also when
    that value cannot be computed)."""
    if not spec["actuators"]:
        return
    dominated = margin_dominated(att)
    # The margin of the same problem at gamma0 = 1 (gamma0 enters the
    # H-infinity data, and with it the margin).
    unit = make_builder(
        model, formulation=spec["formulation"], factors=spec["factors"],
        norm=spec["norm"], gamma0=1.0, gamma_ub=spec["gamma_ub"],
        alpha=alpha, selected=spec["actuators"],
        pw=_check_common(model, spec["norm"], spec["actuators"],
                         spec["scheduled"])[1],
        minimise_gamma0=False, reductions=spec["reductions"])
    delta = margin(unit(1.0, lmi_margin_eps(spec["solver"])))
    if not (dominated or margin(att.problem) > 10.0 * delta):
        return
    g_max = None
    for k in range(3):
        # The minimum-gamma0 solve with a tiny gamma_ub can itself fail
        # numerically (H-infinity at 1000 delta on the wing): then a 10x
        # larger cap, which gives a smaller, still meaningful, suggestion.
        cap = _MEANINGFUL * 10.0**k * delta
        if not cap < spec["gamma_ub"]:
            return
        try:
            g_max = minimum_gamma0(
                model, norm=spec["norm"], gamma_ub=cap,
                actuators=spec["actuators"], scheduled=spec["scheduled"],
                solver=spec["solver"], reductions=spec["reductions"],
                formulation=spec["formulation"], factors=spec["factors"])
            break
        except (InfeasibleSpecificationError, SolverFailureError):
            continue
    gamma0 = spec["gamma0"]
    if g_max is None or gamma0 <= g_max:
        return
    label = "H-infinity" if spec["norm"] == "hinf" else "H2"
    raise LooseSpecificationError(
        f"gamma0 = {gamma0:g} is too loose to bind: the optimal gamma_i "
        f"fall to the LMI margin (relative to the LMI data, gamma0 "
        f"included), which then decides the design or makes it fail "
        f"(without damping the infimum, no actuation, is not attained); "
        f"designs with every gamma_i <= {cap:.3g} already reach an {label} "
        f"bound of {g_max:.4g}, so gamma0 up to about that value (or a few "
        f"times it) is meaningful",
        requested=gamma0, largest_gamma0=g_max)
