"""The wing's quasi-LPV and LTI models, derived from the Drake plant.

This is the "LPV form" stage for the wing (the paper's Section "System
Model", Eq. for :math:`\\rho_i = \\theta_i^2`). Linearising the plant of
:func:`drake_sparse.wing.MakeWingPlant` at ``x = 0, u = w = 0`` gives

.. math::

    A_0 = \\begin{bmatrix} 0 & I \\\\ -M_0^{-1} k_1 & -M_0^{-1} d
    \\end{bmatrix}, \\qquad
    B_u = B_w = \\begin{bmatrix} 0 \\\\ M_0^{-1} B_0 \\end{bmatrix},

with :math:`M_0` the mass matrix at ``q = 0``, :math:`B_0` the force
Jacobian at ``q = 0`` and ``d`` the joint damping. The cubic spring term
:math:`-k_2 q_j^3 = -k_2 \\rho_j q_j` with :math:`\\rho_j = q_j^2` makes the
model affine in :math:`\\rho`:

.. math::

    A(\\rho) = A_0 + \\sum_j \\rho_j A_j, \\qquad
    A_j = \\begin{bmatrix} 0 & 0 \\\\ -k_2 M_0^{-1} e_j e_j^T & 0
    \\end{bmatrix}.

The model is exact in the spring but keeps the mass matrix and the force
Jacobian at their ``q = 0`` values and drops the Coriolis terms; that
geometric nonlinearity is the gap between :math:`A(\\rho(x)) x + B_u u`
and the plant's own derivatives (it grows like :math:`|q|^2`).

The regulated output is ``z = [angle_weight q; rate_weight v;
control_weight u]`` (:class:`OutputWeights`), with ``Dw = 0`` so the H2
norm is finite.
"""

import dataclasses
import math
import numbers
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from pydrake.systems.primitives import Linearize

from drake_sparse.common.errors import InvalidArgumentError
from drake_sparse.model.lpv import AffineLpvModel
from drake_sparse.wing.plant import (
    MakeWingPlant,
    WingParams,
    validated_params,
    wing_plant,
)

__all__ = [
    "OutputWeights",
    "wing_lpv_model",
    "wing_lti_model",
    "wing_parameter_names",
    "wing_scheduling",
]


def wing_parameter_names(num_bars: int) -> list[str]:
    """The LPV model's parameter names, ``rho_j = q_j^2`` (the names
    ``DesignSpec.rate_bounds`` and ``--rate-bound NAME=NU`` take).

    Examples
    --------
    >>> wing_parameter_names(2)
    ['rho_0 = q_0^2', 'rho_1 = q_1^2']
    """
    return [f"rho_{j} = q_{j}^2" for j in range(int(num_bars))]


@dataclass
class OutputWeights:
    """Weights of the regulated output ``z = [a q; r v; c u]``.

    The output ``z`` is dimensionless, so each weight carries the inverse
    unit of what it scales; a weight is "one unit of z per ...". The H2 or
    H-infinity performance level ``gamma0`` is measured in these units.
    A block whose weight is 0 is left out of ``z`` altogether (identically
    zero rows add nothing to either norm and make the H2 SDP degenerate).

    The default is ``z = x`` (``a = r = 1``, ``c = 0``): the control effort
    is limited by the per-actuator bounds ``gamma_i <= gamma_UB`` alone, the
    role the paper gives ``gamma_UB`` ("emulate hardware limitations"). With
    this ``z`` the paper's ``gamma0 = 0.15`` is feasible for both norms at
    both of its ``sqrt(gamma_UB)`` (docs/formulations.md, "Modelling
    choices the paper leaves open").

    Attributes
    ----------
    angle_weight : float
        ``a``, on every joint angle ``q_j`` [1/rad]. Penalises deflection.
    rate_weight : float
        ``r``, on every joint rate ``v_j`` [s/rad]. Penalises oscillation.
    control_weight : float
        ``c``, on every control force ``u_i`` [1/N]. Penalises effort.
    """

    # Weight a on each joint angle q_j in z [1/rad].
    angle_weight: float = 1.0
    # Weight r on each joint rate v_j in z [s/rad].
    rate_weight: float = 1.0
    # Weight c on each control force u_i in z [1/N]; 0 leaves u out of z.
    control_weight: float = 0.0

    def validate(self) -> None:
        """Checks every field.

        Raises
        ------
        ValueError
            Naming the field: every weight must be finite and >= 0, and at
            least one of them > 0.
        """
        for name in ("angle_weight", "rate_weight", "control_weight"):
            # (Declared float; checked here, whatever it holds.)
            value: float = getattr(self, name)
            ok = (
                isinstance(value, numbers.Real)
                and not isinstance(value, bool)
                and math.isfinite(value)
                and value >= 0
            )
            if not ok:
                raise InvalidArgumentError(
                    f"OutputWeights.{name} must be a finite number >= 0, "
                    f"got {value!r}"
                )
        if not (self.angle_weight or self.rate_weight or self.control_weight):
            raise InvalidArgumentError(
                "OutputWeights: angle_weight, rate_weight and control_weight "
                "are all 0, so z would be empty"
            )


def _weights(weights):
    if weights is None:
        return OutputWeights()
    if not isinstance(weights, OutputWeights):
        raise InvalidArgumentError(
            "weights must be an OutputWeights or None, got "
            f"{type(weights).__name__}"
        )
    weights.validate()
    return weights


def _linear_part(params):
    """(A0, B, M0) from Drake: Linearize at x = 0, u = w = 0; mass matrix."""
    n = params.num_bars
    wing = MakeWingPlant(params)
    context = wing.CreateDefaultContext()
    u_port = wing.GetInputPort("u")
    u_port.FixValue(context, np.zeros(n))
    wing.GetInputPort("w").FixValue(context, np.zeros(n))
    context.SetContinuousState(np.zeros(2 * n))  # the equilibrium
    linear = Linearize(
        wing,
        context,
        input_port_index=u_port.get_index(),
        output_port_index=wing.GetOutputPort("state").get_index(),
    )
    plant = wing_plant(wing)
    M0 = plant.CalcMassMatrix(plant.GetMyContextFromRoot(context))
    return np.array(linear.A()), np.array(linear.B()), M0


def _performance_output(n, weights):
    """Cz, Du, Dw of z = [a q; r v; c u], without the blocks of weight 0."""
    eye, zero = np.eye(n), np.zeros((n, n))
    blocks = [
        (weights.angle_weight, np.hstack([eye, zero]), zero),
        (weights.rate_weight, np.hstack([zero, eye]), zero),
        (weights.control_weight, np.zeros((n, 2 * n)), eye),
    ]
    kept = [(c * Cb, c * Db) for c, Cb, Db in blocks if c > 0]
    Cz = np.vstack([Cb for Cb, _ in kept])
    Du = np.vstack([Db for _, Db in kept])
    return Cz, Du, np.zeros((Cz.shape[0], n))


def _check_max_angle(max_angle):
    ok = (
        isinstance(max_angle, numbers.Real)
        and not isinstance(max_angle, bool)
        and math.isfinite(max_angle)
        and max_angle > 0
    )
    if not ok:
        raise InvalidArgumentError(
            "max_angle (the largest joint angle the box covers, in rad) must "
            f"be a finite number > 0, got {max_angle!r}"
        )
    return float(max_angle)


def wing_lpv_model(
    params: WingParams | None = None,
    *,
    max_angle: float = 0.5,
    weights: OutputWeights | None = None,
) -> AffineLpvModel:
    """The wing's quasi-LPV model with ``rho_j = q_j^2``.

    Parameters
    ----------
    params : WingParams, optional
        Defaults to ``WingParams()``.
    max_angle : float, optional
        The largest joint angle ``|q_j|`` [rad] the model must cover; the
        parameter box is ``0 <= rho_j <= max_angle**2``. A design on this
        model is only guaranteed while every ``|q_j| <= max_angle``.
    weights : OutputWeights, optional
        Weights of ``z``; defaults to ``OutputWeights()``.

    Returns
    -------
    AffineLpvModel
        ``nx = 2N``, ``nu = nw = N``, ``nz = N`` per non-zero weight,
        ``num_params = N``;
        ``A`` has coefficients ``[A0, A_0, ..., A_{N-1}]``; ``Bu = Bw`` and
        ``Cz``, ``Du``, ``Dw = 0`` are constant.

    Raises
    ------
    ValueError
        If ``params``, ``max_angle`` or ``weights`` is invalid (the message
        names it).

    Examples
    --------
    >>> from drake_sparse.wing import WingParams
    >>> model = wing_lpv_model(WingParams(num_bars=2), max_angle=0.3)
    >>> model.num_params, model.nx, model.nu, model.nz
    (2, 4, 2, 4)
    >>> model.parameter_names
    ('rho_0 = q_0^2', 'rho_1 = q_1^2')
    """
    p = validated_params(params)
    max_angle = _check_max_angle(max_angle)
    w = _weights(weights)
    n = p.num_bars
    A0, B, M0 = _linear_part(p)
    M0_inv = np.linalg.inv(M0)
    A_coeffs = [A0]
    for j in range(n):
        # -k2 q_j^3 = -k2 rho_j q_j enters the v rows through M0^-1 e_j.
        Aj = np.zeros((2 * n, 2 * n))
        Aj[n:, j] = -p.k2 * M0_inv[:, j]
        A_coeffs.append(Aj)
    Cz, Du, Dw = _performance_output(n, w)
    return AffineLpvModel(
        A=A_coeffs,
        Bu=B,
        Bw=B.copy(),
        Cz=Cz,
        Du=Du,
        Dw=Dw,
        rho_lower=np.zeros(n),
        rho_upper=np.full(n, max_angle**2),
        parameter_names=wing_parameter_names(n),
        name=f"wing{n}_lpv",
    )


def wing_lti_model(
    params: WingParams | None = None,
    *,
    weights: OutputWeights | None = None,
) -> AffineLpvModel:
    """The wing linearised at rest (the cubic spring dropped, ``k2 = 0``).

    Parameters
    ----------
    params : WingParams, optional
        Defaults to ``WingParams()``; its ``k2`` is ignored (set to 0).
    weights : OutputWeights, optional
        Weights of ``z``; defaults to ``OutputWeights()``.

    Returns
    -------
    AffineLpvModel
        The same matrices as :func:`wing_lpv_model`'s at ``rho = 0``, with
        ``num_params = 0`` (one vertex).

    Raises
    ------
    ValueError
        If ``params`` or ``weights`` is invalid.
    """
    p = dataclasses.replace(validated_params(params), k2=0.0)
    w = _weights(weights)
    n = p.num_bars
    A0, B, _ = _linear_part(p)
    Cz, Du, Dw = _performance_output(n, w)
    return AffineLpvModel(
        A=A0, Bu=B, Bw=B.copy(), Cz=Cz, Du=Du, Dw=Dw, name=f"wing{n}_lti"
    )


def wing_scheduling(x: ArrayLike) -> np.ndarray:
    """The scheduling parameter ``rho = q**2`` of a wing state.

    Parameters
    ----------
    x : array_like, shape (2N,)
        The state ``[q; v]``, of float, AutoDiffXd or Expression.

    Returns
    -------
    numpy.ndarray, shape (N,)
        ``q * q`` elementwise, of the same scalar type as ``x``.

    Raises
    ------
    ValueError
        If ``x`` is not a 1-D array of even, non-zero length.

    Examples
    --------
    >>> wing_scheduling([0.1, -0.2, 5.0, 6.0])
    array([0.01, 0.04])
    """
    x = np.asarray(x)
    if x.ndim != 1 or x.size == 0 or x.size % 2:
        raise InvalidArgumentError(
            f"x must be a 1-D state [q; v] of even length 2N, got shape "
            f"{x.shape}"
        )
    q = x[: x.size // 2]
    if x.dtype == object:
        # Drake's symbolic arithmetic can set the FPU "invalid" flag, which
        # numpy would report as a spurious RuntimeWarning.
        with np.errstate(invalid="ignore"):
            return q * q
    return q * q
