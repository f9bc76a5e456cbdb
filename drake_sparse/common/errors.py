"""The errors of the LMI synthesis (re-exported by
:mod:`drake_sparse.lmi.synthesis`)."""

class InfeasibleSpecificationError(ValueError):
    """A bound of the specification cannot be met.

    Attributes
    ----------
    bound : str
        ``"gamma0"`` (the performance bound is below what any design with
        ``gamma_i <= gamma_ub`` achieves) or ``"gamma_ub"`` (no design with
        ``gamma_i <= gamma_ub`` meets the constraints for any ``gamma0``).
    requested : float
        The requested value of that bound.
    feasible_gamma0 : float or None
        The smallest achievable ``gamma0`` for the given ``gamma_ub`` (an
        infimum: ask for a little more), or None when ``bound`` is
        ``"gamma_ub"``.
    """

    def __init__(self, message, *, bound, requested, feasible_gamma0=None):
        super().__init__(message)
        self.bound = bound
        self.requested = float(requested)
        self.feasible_gamma0 = (
            None if feasible_gamma0 is None else float(feasible_gamma0)
        )


class LooseSpecificationError(ValueError):
    """``gamma0`` is so loose that the LMI margin, not ``gamma0``, sets
    the design.

    As ``gamma0`` grows the optimal ``gamma_i`` shrink (on an undamped
    plant the infimum, no actuation, is not attained: ``X`` grows without
    bound); once every ``gamma_i`` is within a small factor of the LMI
    margin ``delta`` the solution says nothing about ``gamma0`` and the
    numerics fail or mislead.

    Attributes
    ----------
    requested : float
        The requested ``gamma0``.
    largest_gamma0 : float
        The smallest ``gamma0`` reachable with every ``gamma_i`` below
        ``1000 delta`` (the largest meaningful bound: designs there already
        use next to no actuation).
    """

    def __init__(self, message, *, requested, largest_gamma0):
        super().__init__(message)
        self.requested = float(requested)
        self.largest_gamma0 = float(largest_gamma0)


class SolverFailureError(RuntimeError):
    """The solver failed numerically (after retries with problem scaling).

    Attributes
    ----------
    status : str
        The solver's own status of the last attempt (for example Clarabel's
        ``"InsufficientProgress"``), or a description of the violated LMI
        when the solver reported success at a point that does not satisfy
        the LMIs.
    """

    def __init__(self, message, *, status):
        super().__init__(message)
        self.status = str(status)


class SolverUnavailableError(ValueError):
    """The requested solver is unknown, not installed or not licensed.

    Attributes
    ----------
    available : list of str
        The solver names that can be used here.
    """

    def __init__(self, message, *, available):
        super().__init__(message)
        self.available = list(available)
