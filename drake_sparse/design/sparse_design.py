"""The result of a sparse-actuation design and its JSON file.

A :class:`SparseDesign` holds everything needed to use and to re-check a
design: the plant (:class:`~drake_sparse.model.lpv.AffineLpvModel`), the LMI
variables ``X``, ``W``, ``Gamma`` (and ``Z`` for H2), the active actuators,
the reweighting history and the certificate of
:func:`drake_sparse.certify.certify.certify_design`. The gain is
``K(rho) = W(rho) X^-1`` with ``W(rho) = W_0 + sum_j rho_j W_j``.

Design file (one JSON object, written by :meth:`SparseDesign.save`)
-------------------------------------------------------------------
All matrices are nested lists (row-major), all actuator and parameter
indices are 0-based, and floats are written with Python's shortest
round-trip repr, so loading gives back the saved arrays bit for bit. The
file is strict JSON (no NaN or Infinity; non-finite numbers in the solver
statistics and certificate are written as the strings ``"inf"``, ``"-inf"``,
``"nan"``). Keys:

``format``
    ``"drake_sparse.SparseDesign"``.
``version``
    ``1`` (an integer; incremented on incompatible changes).
``norm``
    ``"hinf"`` (Theorem 1) or ``"h2"`` (Theorem 2).
``gamma0``
    The performance bound: ``||G_{w->z}||_{Hinf or H2} < gamma0``.
``gamma_ub``
    The upper bound imposed on every ``gamma_i`` (hardware limit); the
    string ``"inf"`` when there is none.
``scheduled``
    true when ``W`` (so ``K``) depends on rho; false for a constant gain.
``actuators``
    The active actuators, sorted, 0-based.
``gammas``
    ``[gamma_0, ..., gamma_{nu-1}]``: ``||G_{w->u_i}||_H2^2 < gamma_i``;
    0 for pruned actuators.
``X``
    ``nx x nx``, the constant Lyapunov matrix (symmetric, positive definite).
``W``
    ``(1 + p) x nu x nx`` when scheduled (``W[0]`` = ``W_0``, ``W[j]`` the
    coefficient of ``rho_{j-1}``), ``1 x nu x nx`` otherwise; rows of pruned
    actuators are exactly 0.
``Z``
    ``nz x nz`` (H2) or null (H-infinity).
``gain_coefficients``
    ``K_j = W_j X^-1``, same shape as ``W``, so that
    ``K(rho) = K_0 + sum_j rho_j K_j``. Derived (checked against ``W`` and
    ``X`` on load); kept so that the gain can be used without inverting X.
``model``
    The LPV plant, :meth:`AffineLpvModel.to_dict`: ``A``, ``Bu``, ``Bw``,
    ``Cz``, ``Du``, ``Dw`` each ``(1 + p) x rows x cols`` (coefficient 0
    first, then one per parameter), ``rho_lower``, ``rho_upper`` (the box),
    ``parameter_names``, ``name``, and optionally ``operating_point``
    (``x_op``, ``u_op``, and ``x_op_j``, ``u_op_j`` when it depends on rho:
    the equilibrium the model was linearised at, which the controller
    regulates to; absent in older files and for models about the origin).
``history``
    One object per LMI solve of the reweighting: ``iteration``, ``stage``
    (``"reweight"``, ``"final"`` or ``"restore"``), ``weights`` (alpha),
    ``gammas``, ``objective``, ``active_set``, ``solve_time`` [s],
    ``status``.
``solver_stats``
    Solver name, times and sizes (free-form, JSON-ready).
``certificate``
    :meth:`Certificate.to_dict`: ``passed``, ``failures``,
    ``margins`` (LMI eigenvalues, ``min_eig_X``,
    ``max_closed_loop_real_part``, ``performance_norm`` and ratio,
    ``actuator_h2_norm`` and ratio, point counts), ``norm``, ``gamma0``,
    ``actuators``, ``gamma_ub`` and ``seed`` checked, ``tolerances``,
    ``notes``, ``checks`` (per check its value, relation, threshold,
    tolerance and whether it held ``strict`` or only within tolerance),
    ``solver_status`` (of the final solve), ``fingerprints`` (SHA-256 of
    the model's matrices and box, ``X``, ``W``, ``gammas``, ``Z``).
    :meth:`SparseDesign.load` refuses a file whose certificate is null or
    failed (unless ``allow_uncertified=True``) or does not fit the file's
    data or specification (each recorded check's threshold, tolerance and
    value against ``gamma0``, ``gamma_ub``, ``norm``, ``actuators``,
    ``gammas``); certificates written before ``checks`` and
    ``fingerprints`` were kept are still read (and re-run on load).
``formulation``
    ``"vertices"``, ``"multiplier"`` or ``"cuts"``: the LMI formulation of
    the solve (absent in older files: ``"vertices"``).
``multipliers``
    null, or for ``"multiplier"`` what its box certificate re-evaluates
    (:func:`drake_sparse.certify.box.box_lmi_eigenvalues`): ``center``,
    ``half_width``, the factors ``L``, ``R``, ``V``, ``W_c``,
    ``eliminated`` and ``lmis`` (each with its multipliers ``S``).
``X_coeffs``, ``rate_bounds``, ``pdlf``
    Optional (absent for a constant ``X``): a parameter-dependent Lyapunov
    matrix ``X(rho) = X_0 + sum_j rho_j X_j`` (``(1 + p) x nx x nx``,
    :mod:`drake_sparse.lmi.pdlf`), the rate bounds it was designed for
    (``p`` numbers, ``"inf"`` for unbounded) and its multi-convexity
    slacks (``slacks``). ``X`` is then ``X(rho)`` at the box centre,
    ``gain_coefficients`` is null (``K(rho) = W(rho) X(rho)^-1`` is not
    affine) and the certificate checks the ``(rho, d rho/dt)`` box.
``failures``
    null (absent in older files), or the failures the design tolerates
    (:class:`~drake_sparse.common.spec.FailureSpec`): ``k``,
    ``gamma0_failed``, ``mode`` (``"passive"`` or ``"reconfigure"``).
``bank``
    null (absent in older files; always for a passive design), or for
    ``"reconfigure"`` one object per failure scenario of up to ``k`` of the
    active actuators (:mod:`drake_sparse.design.bank`): ``failed``, ``X``,
    ``W``, ``Z``, ``gain_coefficients``; rows of the failed and the pruned
    actuators exactly zero.
``failure_certificate``
    null (absent in older files), or the per-scenario certificate of a
    tolerant design
    (:meth:`drake_sparse.certify.failures.FailureCertificate.to_dict`:
    ``passed``, ``failures``, ``k``, ``gamma0_failed``, ``mode``,
    ``scenarios``, ``checks``, ``tolerances``, ``num_points``, ``seed``,
    ``notes``, ``worst_norm``). :meth:`SparseDesign.load` refuses a
    tolerant design whose per-scenario certificate is missing or failed
    (unless ``allow_uncertified=True``).
``scenario_lyapunov``
    absent (older files, and a passive design with the common ``X``), or
    for a passive design with a Lyapunov matrix per scenario
    (:mod:`drake_sparse.lmi.passive`) one object per failure scenario as
    in ``bank`` (``failed``, ``X`` = ``X_F``, ``W`` = ``K X_F`` with the
    failed rows zero, ``Z``, ``gain_coefficients``): the certificate's LMI
    data of each scenario; the controller is the healthy one.
``scenario_Z``
    null (absent in older files), or for a passive H2 design Theorem 2's
    slack of each failure scenario: a list of objects ``failed``, ``Z``
    (``nz x nz``), in the order of the bank.

To verify a design without this package: rebuild the matrices of ``model``
at each vertex of the box ``[rho_lower, rho_upper]``, evaluate the LMIs of
Theorem 1 or 2 with ``X``, ``W(rho)``, ``gammas`` (and ``Z``), or close the
loop with ``K(rho)`` and compute the norms.

The file is read and written by :mod:`drake_sparse.design.design_file`, its
numbers checked on load by :mod:`drake_sparse.design.checks`; the text
report is :mod:`drake_sparse.design.report`.
"""

import dataclasses
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Self

import numpy as np
from numpy.typing import ArrayLike

from drake_sparse.certify.certificate import Certificate
from drake_sparse.common.codec import encode
from drake_sparse.common.errors import DesignFileError, InvalidArgumentError
from drake_sparse.common.spec import (
    FailureSpec,
    failure_scenarios,
    validate_actuators,
    validate_norm,
)
from drake_sparse.design.bank import (
    ScenarioController,
    bank_to_json,
    check_bank_numbers,
)
from drake_sparse.design.checks import (
    as_array,
    check_certificate,
    check_model_matches,
    check_numbers,
)
from drake_sparse.design.checks import recertify as _recertify
from drake_sparse.design.design_file import (
    DESIGN_FORMAT,
    DESIGN_VERSION,
    design_kwargs,
    read_design_file,
    write_design_file,
)
from drake_sparse.design.history import ReweightIteration
from drake_sparse.design.report import design_summary
from drake_sparse.model.lpv import AffineLpvModel, check_rate_bounds
from drake_sparse.model.operating_point import OperatingPoint

__all__ = [
    "SparseDesign",
]


@dataclass
class SparseDesign:
    """A sparse-actuation state-feedback design (Theorem 1 or 2).

    Attributes
    ----------
    norm : str
        ``"hinf"`` or ``"h2"``.
    gamma0 : float
        The performance bound.
    gamma_ub : float
        The upper bound imposed on every gamma_i.
    actuators : list of int
        The active actuators (sorted, 0-based).
    gammas : numpy.ndarray, shape (nu,)
        The per-actuator bounds ``||G_{w->u_i}||_H2^2 < gamma_i``.
    X : numpy.ndarray, shape (nx, nx)
        Constant Lyapunov matrix.
    W : numpy.ndarray, shape (1 + p, nu, nx) or (1, nu, nx)
        ``W(rho) = W_0 + sum_j rho_j W_j``; one slice for a constant gain;
        rows of pruned actuators exactly zero.
    Z : numpy.ndarray, shape (nz, nz), or None
        Theorem 2's slack (H2 only).
    model : AffineLpvModel
        The plant, with all nu candidate actuators.
    scheduled : bool
        Whether ``W`` depends on rho.
    history : list of ReweightIteration
        The LMI solves that led to this design.
    solver_stats : dict
        Solver name, times and sizes (JSON-ready values).
    certificate : Certificate or None
        The result of :func:`drake_sparse.certify.certify.certify_design`.
    formulation : str
        The LMI formulation the design came from, ``"vertices"``,
        ``"multiplier"`` or ``"cuts"`` (:mod:`drake_sparse.lmi.formulations`).
    multipliers : dict or None
        For ``"multiplier"``: the multipliers and factors its box
        certificate re-evaluates (``LmiSolution.multipliers``).
    failures : FailureSpec or None
        The actuator failures the design tolerates (None: none; the shared
        contract's failure mode ``"none"``).
    bank : list of ScenarioController or None
        For ``failures.mode == "reconfigure"``: the controller of every
        failure scenario (:func:`~drake_sparse.common.spec.failure_scenarios`
        of the active actuators, in that order); None otherwise.
    passive_Z : list of numpy.ndarray or None
        For a passive H2 design: Theorem 2's slack ``Z_F`` of each failure
        scenario, in that order (:meth:`scenario_Z`); None otherwise.
    scenario_lyapunov : list of ScenarioController or None
        For a passive design with a Lyapunov matrix per scenario
        (:mod:`drake_sparse.lmi.passive`): each scenario's ``X_F`` and
        ``W_F = K X_F`` (rows of the failed actuators zero), in the order
        of the scenarios; None for the common ``X``.
    failure_certificate : dict or None
        The per-scenario certificate of a tolerant design, as
        :meth:`~drake_sparse.certify.failures.FailureCertificate.to_dict`
        gives it (JSON-ready).

    Raises
    ------
    ValueError
        On construction, for inconsistent shapes, an unknown norm, or
        nonzero ``W`` rows of a pruned actuator.
    """

    norm: str
    gamma0: float
    gamma_ub: float
    actuators: list[int]
    gammas: np.ndarray
    X: np.ndarray
    W: np.ndarray
    Z: np.ndarray | None
    model: AffineLpvModel
    scheduled: bool
    history: list[ReweightIteration] = field(default_factory=list)
    solver_stats: dict = field(default_factory=dict)
    certificate: Certificate | None = None
    formulation: str = "vertices"
    multipliers: dict | None = None
    failures: FailureSpec | None = None
    bank: list[ScenarioController] | None = None
    passive_Z: list[np.ndarray] | None = None
    failure_certificate: dict | None = None
    scenario_lyapunov: list[ScenarioController] | None = None
    X_coeffs: np.ndarray | None = None
    rate_bounds: np.ndarray | None = None
    pdlf: dict | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.model, AffineLpvModel):
            raise InvalidArgumentError(
                "model must be an AffineLpvModel, got "
                f"{type(self.model).__name__}"
            )
        validate_norm(self.norm)
        self.gamma0 = float(self.gamma0)
        if not (math.isfinite(self.gamma0) and self.gamma0 > 0):
            raise InvalidArgumentError(
                f"gamma0 must be positive and finite, got {self.gamma0}"
            )
        # gamma_ub = inf means "no bound" (written "inf" in the file).
        self.gamma_ub = float(self.gamma_ub)
        if not self.gamma_ub > 0:
            raise InvalidArgumentError(
                f"gamma_ub must be positive, got {self.gamma_ub}"
            )
        m = self.model
        nx, nu, nz, p = m.nx, m.nu, m.nz, m.num_params
        self.scheduled = bool(self.scheduled)
        self.X = as_array("X", self.X, (nx, nx))
        self.W = as_array("W", self.W, ndim=3)
        # A scheduled design on a model whose matrices do not depend on rho
        # may carry one slice (the synthesis drops the unused W_j).
        if not self.scheduled or p == 0:
            allowed: tuple[int, ...] = (1,)
        else:
            allowed = (1, 1 + p) if m.is_lti else (1 + p,)
        if self.W.shape[1:] != (nu, nx) or self.W.shape[0] not in allowed:
            raise InvalidArgumentError(
                f"W must have shape ({' or '.join(map(str, allowed))}, {nu}, "
                f"{nx}) for a {'scheduled' if self.scheduled else 'constant'}"
                f" gain on a model with {p} parameters, got {self.W.shape}"
            )
        self.gammas = as_array("gammas", self.gammas, (nu,))
        if self.Z is not None:
            self.Z = as_array("Z", self.Z, (nz, nz))
        elif self.norm == "h2":
            raise InvalidArgumentError(
                'Z is required for norm="h2" (Theorem 2)'
            )
        self.actuators = act = validate_actuators(self.actuators, nu)
        for i in range(nu):
            if i not in act and np.any(self.W[:, i, :]):
                raise InvalidArgumentError(
                    f"actuator {i} is not active but its rows of W are not "
                    "exactly zero"
                )
        self.history = list(self.history)
        self.solver_stats = dict(self.solver_stats)
        if self.formulation not in ("vertices", "multiplier", "cuts"):
            raise InvalidArgumentError(
                "formulation must be 'vertices', 'multiplier' or 'cuts', got "
                f"{self.formulation!r}"
            )
        if self.multipliers is not None and not isinstance(
                self.multipliers, dict):
            raise InvalidArgumentError("multipliers must be a dict or None")
        if self.certificate is not None and not isinstance(
            self.certificate, Certificate
        ):
            raise InvalidArgumentError(
                "certificate must be a Certificate or None, got "
                f"{type(self.certificate).__name__}"
            )
        self._check_failures()
        self._check_pdlf()

    def _check_pdlf(self) -> None:
        """A parameter-dependent X fits the model and its rate bounds."""
        if self.X_coeffs is None:
            if self.rate_bounds is not None or self.pdlf is not None:
                raise InvalidArgumentError(
                    "rate_bounds and pdlf need X_coeffs")
            return
        m = self.model
        p, nx = m.num_params, m.nx
        self.X_coeffs = as_array("X_coeffs", self.X_coeffs, (1 + p, nx, nx))
        self.rate_bounds = check_rate_bounds(self.rate_bounds, p)
        for j in range(p):
            if not math.isfinite(self.rate_bounds[j]) and np.any(
                    self.X_coeffs[1 + j]):
                raise InvalidArgumentError(
                    f"X_coeffs[{1 + j}] must be 0: parameter {j} has no "
                    "rate bound")
        if self.pdlf is not None and not isinstance(self.pdlf, dict):
            raise InvalidArgumentError("pdlf must be a dict or None")

    def X_at(self, rho: ArrayLike = ()) -> np.ndarray:
        """The Lyapunov matrix ``X(rho)`` (``X`` when it is constant).

        Parameters
        ----------
        rho : array_like, shape (p,)

        Returns
        -------
        numpy.ndarray, shape (nx, nx)
        """
        if self.X_coeffs is None:
            return self.X
        r = self.model.check_rho(rho)
        return self.X_coeffs[0] + np.tensordot(r, self.X_coeffs[1:], axes=1)

    def _check_failures(self) -> None:
        """The failure specification fits the design; the bank is there
        exactly for a reconfiguring design, one controller per scenario."""
        f = self.failures
        if f is None:
            if self.bank is not None or self.passive_Z is not None or (
                    self.scenario_lyapunov is not None):
                raise InvalidArgumentError(
                    "bank, passive_Z and scenario_lyapunov need failures")
            return
        if not isinstance(f, FailureSpec):
            raise InvalidArgumentError(
                f"failures must be a FailureSpec or None, got "
                f"{type(f).__name__}")
        f.validate(gamma0=self.gamma0, actuators=self.actuators)
        if f.mode == "passive":
            if self.bank is not None:
                raise InvalidArgumentError(
                    "bank must be None for failures with mode 'passive'")
            if self.passive_Z is not None:
                nz = self.model.nz
                want_n = len(list(failure_scenarios(self.actuators, f.k)))
                self.passive_Z = [as_array("passive_Z", Z, (nz, nz))
                                  for Z in self.passive_Z]
                if self.norm != "h2" or len(self.passive_Z) != want_n:
                    raise InvalidArgumentError(
                        f"passive_Z must hold one {nz} x {nz} Z per failure "
                        f"scenario ({want_n}) of an H2 design")
            if self.scenario_lyapunov is not None:
                self.scenario_lyapunov = list(self.scenario_lyapunov)
                self._check_scenario_controllers(self.scenario_lyapunov,
                                                 "scenario_lyapunov")
            return
        if self.passive_Z is not None or self.scenario_lyapunov is not None:
            raise InvalidArgumentError(
                "passive_Z and scenario_lyapunov are for failures with mode "
                "'passive'")
        if self.bank is None:
            raise InvalidArgumentError(
                "bank is required for failures with mode 'reconfigure'")
        self.bank = list(self.bank)
        self._check_scenario_controllers(self.bank, "bank")

    def _check_scenario_controllers(self, held: list[ScenarioController],
                                    what: str) -> None:
        """One entry per scenario, in order; shapes; zero rows."""
        assert self.failures is not None
        want = list(failure_scenarios(self.actuators, self.failures.k))
        got = [c.failed for c in held]
        if got != want:
            raise InvalidArgumentError(
                f"{what} must hold one controller per failure scenario "
                f"{want}, in that order, got {got}")
        for c in held:
            if c.X.shape != self.X.shape or c.W.shape != self.W.shape:
                raise InvalidArgumentError(
                    f"bank controller {list(c.failed)}: shapes X "
                    f"{c.X.shape}, W {c.W.shape} differ from the design's")
            off = set(self.pruned) | set(c.failed)
            if any(np.any(c.W[:, i, :]) for i in off):
                raise InvalidArgumentError(
                    f"bank controller {list(c.failed)}: rows of W of the "
                    "failed or pruned actuators are not exactly zero")
            if (c.Z is None) != (self.Z is None):
                raise InvalidArgumentError(
                    f"bank controller {list(c.failed)}: Z must be given "
                    "exactly for norm 'h2'")

    @property
    def operating_point(self) -> OperatingPoint | None:
        """The equilibrium ``(x_op, u_op)`` the design regulates to.

        The model's (``model.operating_point``, recorded where it was
        linearised); None means ``x = 0, u = 0``. The controller applies
        ``u = u_op(rho) + K(rho) (x - x_op(rho))``; when the trim ``u_op``
        uses actuators the design pruned, the closed loop moves it onto the
        active ones (``OperatingPoint.on_actuators``) or refuses the plant.
        """
        return self.model.operating_point

    def with_operating_point(
        self, operating_point: OperatingPoint | None
    ) -> "SparseDesign":
        """The same design about another operating point.

        The gains, the certificate and the model's matrices are unchanged
        (the certificate covers the matrices, which hold at whatever point
        they were linearised); only ``model.operating_point`` is replaced.
        The closed loop checks that the plant is at equilibrium there.
        """
        return dataclasses.replace(
            self, model=self.model.with_operating_point(operating_point)
        )

    @property
    def pruned(self) -> list[int]:
        """The actuators not in the design (sorted, 0-based)."""
        return [i for i in range(self.model.nu) if i not in self.actuators]

    def gain_coefficients(self) -> np.ndarray:
        """The gain's coefficients ``[K_0, K_1, ..., K_p]``, ``K_j = W_j X^-1``.

        Returns
        -------
        numpy.ndarray, shape (1 + p, nu, nx) or (1, nu, nx)
            ``K(rho) = K_0 + sum_j rho_j K_j`` (one slice for a constant
            gain); rows of pruned actuators exactly zero.
        """
        if self.X_coeffs is not None:
            raise InvalidArgumentError(
                "this design has a parameter-dependent X: K(rho) = W(rho) "
                "X(rho)^-1 is not affine in rho; use gain(rho)")
        # X is symmetric: W_j X^-1 = (X^-1 W_j^T)^T.
        K = np.stack([np.linalg.solve(self.X, Wj.T).T for Wj in self.W])
        K[:, self.pruned, :] = 0.0
        return K

    def gain(self, rho: ArrayLike = ()) -> np.ndarray:
        """The gain ``K(rho) = W(rho) X^-1`` at ``rho``.

        Parameters
        ----------
        rho : array_like, shape (p,)
            A parameter value; evaluated as given (not clipped to the box).
            May be omitted for a constant gain.

        Returns
        -------
        numpy.ndarray, shape (nu, nx)
        """
        if self.X_coeffs is not None:
            r = self.model.check_rho(rho)
            Wr = (self.W[0] if self.W.shape[0] == 1 else
                  self.W[0] + np.tensordot(r, self.W[1:], axes=1))
            K = np.linalg.solve(self.X_at(r), Wr.T).T
            K[self.pruned, :] = 0.0
            return K
        K = self.gain_coefficients()
        if K.shape[0] == 1:
            if np.size(rho):
                self.model.check_rho(rho)
            return K[0]
        r = self.model.check_rho(rho)
        return K[0] + np.tensordot(r, K[1:], axes=1)

    def scenario_gain(self, failed: Sequence[int],
                      rho: ArrayLike = ()) -> np.ndarray:
        """The gain acting when the actuators ``failed`` have failed.

        Passive design (or none): :meth:`gain` with the failed rows zeroed
        (their forces are zero whatever is commanded). Reconfiguring
        design: the bank's gain for the failed active actuators (failing a
        pruned actuator changes nothing; no failed active actuator is the
        healthy gain); a scenario the bank has no controller for (more
        than ``k`` failures) gets the healthy gain with the failed rows
        zeroed, as if no switch happened.

        Parameters
        ----------
        failed : sequence of int
            The failed actuators (0-based; any order).
        rho : array_like, shape (p,)
            A parameter value (may be omitted for a constant gain).

        Returns
        -------
        numpy.ndarray, shape (nu, nx)
            Rows of the failed and pruned actuators zero.

        Raises
        ------
        InvalidArgumentError
            For an index out of range or repeated.

        Examples
        --------
        >>> import numpy as np
        >>> from drake_sparse.model.lpv import AffineLpvModel
        >>> m = AffineLpvModel(A=-np.eye(2), Bu=np.eye(2),
        ...     Bw=np.ones((2, 1)), Cz=np.eye(2), Du=np.zeros((2, 2)),
        ...     Dw=np.zeros((2, 1)))
        >>> d = SparseDesign(norm="hinf", gamma0=1.0, gamma_ub=10.0,
        ...     actuators=[0, 1], gammas=[1.0, 1.0], X=np.eye(2),
        ...     W=-np.eye(2)[None], Z=None, model=m, scheduled=False)
        >>> d.scenario_gain([1])[1]  # actuator 1 failed: its row is 0
        array([0., 0.])
        """
        f = validate_actuators(failed, self.model.nu, name="failed")
        K = self.gain(rho)
        scen = tuple(i for i in f if i in self.actuators)
        if not scen:
            return K
        if self.bank is not None:
            for c in self.bank:
                if c.failed == scen:
                    if c.W.shape[0] > 1:
                        rho = self.model.check_rho(rho)
                    Ks = c.gain(rho)
                    Ks[self.pruned, :] = 0.0
                    return Ks
        K = K.copy()
        K[list(scen), :] = 0.0
        return K

    def scenario_gain_coefficients(self, failed: Sequence[int],
                                   ) -> np.ndarray:
        """The coefficients of :meth:`scenario_gain`, ``[K_F0, ...,
        K_Fp]`` with ``K_F(rho) = K_F0 + sum_j rho_j K_Fj``.

        Returns
        -------
        numpy.ndarray, shape (1 + p, nu, nx) or (1, nu, nx)
            Rows of the failed and pruned actuators zero.
        """
        f = validate_actuators(failed, self.model.nu, name="failed")
        scen = tuple(i for i in f if i in self.actuators)
        if self.bank is not None and scen:
            for c in self.bank:
                if c.failed == scen:
                    K = c.gain_coefficients()
                    K[:, self.pruned, :] = 0.0
                    return K
        K = self.gain_coefficients()
        K[:, list(scen), :] = 0.0
        return K

    def scenario_Z(self, failed: Sequence[int]) -> np.ndarray | None:
        """Theorem 2's slack of the failure scenario ``failed`` (H2).

        Returns
        -------
        numpy.ndarray or None
            The passive design's ``Z_F`` or the bank's; None when the
            design holds none (H-infinity, no failures, not a scenario).
        """
        scen = tuple(sorted(int(i) for i in failed))
        if self.failures is None:
            return None
        scenarios = list(failure_scenarios(self.actuators, self.failures.k))
        if scen not in scenarios:
            return None
        if self.bank is not None:
            return self.bank[scenarios.index(scen)].Z
        if self.passive_Z is None:
            return None
        return self.passive_Z[scenarios.index(scen)]

    # ------------------------------------------------------------ JSON --

    def to_dict(self) -> dict[str, Any]:
        """The design as a JSON-ready dict (keys: the module docstring)."""
        return {
            "format": DESIGN_FORMAT,
            "version": DESIGN_VERSION,
            "norm": self.norm,
            "gamma0": self.gamma0,
            "gamma_ub": encode(self.gamma_ub),
            "scheduled": self.scheduled,
            "actuators": list(self.actuators),
            "gammas": self.gammas.tolist(),
            "X": self.X.tolist(),
            "W": self.W.tolist(),
            "Z": None if self.Z is None else self.Z.tolist(),
            "gain_coefficients": (None if self.X_coeffs is not None else
                                  self.gain_coefficients().tolist()),
            "model": self.model.to_dict(),
            "history": [h.to_dict() for h in self.history],
            "solver_stats": encode(self.solver_stats),
            "certificate": (
                None if self.certificate is None
                else self.certificate.to_dict()
            ),
            "formulation": self.formulation,
            "multipliers": encode(self.multipliers),
            "failures": (None if self.failures is None
                         else self.failures.to_dict()),
            "bank": bank_to_json(self.bank),
            "failure_certificate": encode(self.failure_certificate),
            **({} if self.scenario_lyapunov is None else {
                "scenario_lyapunov": bank_to_json(self.scenario_lyapunov)}),
            "scenario_Z": None if self.passive_Z is None else [
                {"failed": list(sc), "Z": Z.tolist()}
                for sc, Z in zip(failure_scenarios(
                    self.actuators, self.failures.k if self.failures
                    else 0), self.passive_Z, strict=True)],
            **({} if self.X_coeffs is None else {
                "X_coeffs": self.X_coeffs.tolist(),
                "rate_bounds": [encode(float(v)) for v in
                                np.reshape(np.asarray(self.rate_bounds,
                                                      dtype=float), -1)],
                "pdlf": encode(self.pdlf),
            }),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], *, recertify: bool = False,
                  allow_uncertified: bool = False) -> Self:
        """Inverse of :meth:`to_dict`, validating every key and invariant.

        Besides the types and shapes of every key, it checks what can be
        checked cheaply (no LMI and no norm is evaluated): ``X`` symmetric
        (to ``1e-9`` relative) and positive definite (Cholesky);
        ``gain_coefficients`` equal to ``W_j X^-1`` (to ``1e-9`` of the
        largest gain); ``gamma_i >= 0``, ``gamma_i <= gamma_ub`` (to the
        certificate's ``1e-6`` relative), ``gamma_i > 0`` for active and
        ``gamma_i = 0`` and exactly zero rows of ``W`` and of
        ``gain_coefficients`` for pruned actuators; a certificate that is
        present and passed; its ``norm``, ``gamma0``, ``actuators`` and
        ``gamma_ub`` equal to the design's; and the SHA-256 fingerprints
        it recorded of ``model``, ``X``, ``W``, ``gammas`` and ``Z`` equal
        to those of the file's data, so that any edit of a number after
        certification is refused; and every check it recorded consistent
        with that specification (``check_records_fit_specification`` in
        ``design_checks``: the threshold and tolerance each used,
        the worst norm it measured within its tolerance of ``gamma0``, the
        checks of exactly the active actuators, verdicts and margins that
        are those of the recorded numbers, tolerances no looser than the
        package's), so that a specification edited together with the
        certificate's copy of it is refused too (unless ``recertify``,
        which re-runs the checks instead). A certificate without fingerprints
        (written by an earlier version) is re-run instead, as with
        ``recertify=True``.

        Parameters
        ----------
        d : dict
            As written by :meth:`to_dict`.
        recertify : bool
            Also re-run :func:`~drake_sparse.certify.certify.certify_design` on
            the
            file's own data (the same frozen rho: the vertices and
            ``num_samples`` points of the recorded seed; the recorded
            solver status is kept) and refuse the design when it fails;
            the fresh certificate replaces the stored one.
        allow_uncertified : bool
            Accept a design whose certificate is missing or failed (to
            inspect it; the controller still refuses it unless told
            otherwise). The other checks still apply.

        Raises
        ------
        DesignFileError
            (a ValueError) naming the missing, malformed or inconsistent
            key.
        """
        try:
            design = cls(**design_kwargs(d))
        except DesignFileError:
            raise
        except ValueError as e:
            raise DesignFileError(str(e)) from None
        check_numbers(design, d)
        check_bank_numbers(design.bank, d.get("bank"))
        check_bank_numbers(design.scenario_lyapunov,
                           d.get("scenario_lyapunov"))
        fc = design.failure_certificate
        if design.failures is not None and not allow_uncertified and (
                fc is None or fc.get("passed") is not True):
            raise DesignFileError(
                "key 'failure_certificate': "
                + ("missing" if fc is None else "failed")
                + " for a design with failures (its per-scenario "
                "certificate; allow_uncertified=True to inspect it)")
        check_certificate(design, allow_uncertified=allow_uncertified,
                          recertify=recertify)
        cert = design.certificate
        if recertify or (cert is not None and not cert.fingerprints):
            # A certificate without fingerprints (written before they were
            # kept) cannot show that the data it checked is this data.
            design.certificate = _recertify(design)
        return design

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Writes the design to one JSON file, atomically.

        The JSON is written to a temporary file in the same folder and moved
        over ``path`` with ``os.replace``, so ``path`` never holds a
        half-written design.

        Parameters
        ----------
        path : str or os.PathLike
            The file to write (parent folder must exist).

        Returns
        -------
        pathlib.Path
            ``path``.
        """
        return write_design_file(path, self.to_dict())

    @classmethod
    def load(cls, path: str | os.PathLike[str], *, recertify: bool = False,
             allow_uncertified: bool = False) -> Self:
        """Reads a design written by :meth:`save`, checking it.

        Every invariant that can be checked cheaply is checked (see
        :meth:`from_dict`): a design whose certificate is missing or
        failed, whose numbers do not fit together (``X`` not symmetric
        positive definite, gains not ``W X^-1``, ``gamma_i`` negative or
        above ``gamma_ub``, a pruned actuator with a gain) or whose
        ``model``, ``X``, ``W``, ``gammas``, ``Z``, ``gamma0`` differ from
        what its certificate checked is refused.

        Parameters
        ----------
        path : str or os.PathLike
            The design file.
        recertify : bool
            Re-run the certificate on the file's own data and refuse the
            design when it fails (about as long as the certificate took
            when the design was made: seconds for the 5-bar wing).
        allow_uncertified : bool
            Accept a missing or failed certificate (for inspection).

        Raises
        ------
        DesignFileError
            (a ValueError) for a file that is not UTF-8 text, not strict
            JSON, not a valid design or not consistent with its
            certificate; one line that names the file and the bad key.
        FileNotFoundError
            When ``path`` does not exist.
        """
        path = Path(path)
        d = read_design_file(path)
        try:
            return cls.from_dict(d, recertify=recertify,
                                 allow_uncertified=allow_uncertified)
        except DesignFileError as e:
            raise DesignFileError(f"design file {path}: {e}") from None

    def check_model(self, model: AffineLpvModel, *, rtol: float = 1e-6,
                    atol: float = 1e-9,
                    matrices: Sequence[str] = ("A", "Bu", "Bw", "Cz", "Du",
                                               "Dw"),
                    box: bool = True) -> None:
        """Raises unless ``model`` is this design's model, up to rounding.

        See :func:`drake_sparse.design.checks.check_model_matches` (this
        calls it with ``self``): every coefficient of every matrix within
        ``atol + rtol * max |design coefficient|``, the plant's box inside
        the design's. The defaults accept a model rebuilt from the same
        parameters (equal up to rounding) and refuse physical changes (0.1
        % more stiffness on the wing moves entries by 1e-3 relative); the
        certificate covers the design's model only. ``matrices`` and
        ``box`` restrict the comparison (e.g. ``("A", "Bu", "Bw")`` and
        ``box=False`` for the physical plant alone).

        Raises
        ------
        ModelMismatchError
            (a ValueError) naming the first dimension, matrix, coefficient
            and entry, or box bound, that differs.
        """
        check_model_matches(self, model, rtol=rtol, atol=atol,
                            matrices=matrices, box=box)

    # --------------------------------------------------------- reports --

    def __repr__(self) -> str:
        """One line: what the design is (:meth:`summary` for the table;
        the matrices are attributes, not part of the repr)."""
        cert = self.certificate
        certified = None if cert is None else bool(cert.passed)
        return (
            f"SparseDesign(norm={self.norm!r}, gamma0={self.gamma0:g}, "
            f"actuators={list(self.actuators)}, nx={self.model.nx}, "
            f"nu={self.model.nu}, gain={self._gain_kind()!r}, "
            f"certified={certified})"
        )

    def _gain_kind(self) -> str:
        # An LTI model has one vertex: nothing to schedule on, whatever the
        # file's ``scheduled`` flag says.
        if self.model.num_params == 0:
            return "LTI"
        return "scheduled" if self.W.shape[0] > 1 else "constant"

    def summary(self) -> str:
        """A plain-text table of the design and its certificate.

        Returns
        -------
        str
        """
        return design_summary(self)
