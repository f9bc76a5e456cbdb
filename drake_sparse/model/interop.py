"""State-space objects of python-control and scipy, in and out.

In: an LTI plant given as ``control.StateSpace`` or
``scipy.signal.StateSpace`` (continuous time), with the caller saying which
inputs are candidate actuators ``u``, which are disturbances ``w``, and
which outputs are the regulated outputs ``z``, becomes an
:class:`~drake_sparse.model.lpv.AffineLpvModel` with no parameters
(:func:`lti_from_statespace`).

Out: a model frozen at one ``rho`` (:func:`model_statespace`), or a
design's closed loop ``w -> z`` (and, if asked, ``w -> u``) at a frozen
``rho`` (:func:`closed_loop_statespace`), as a python-control or scipy
object, for the analysis tools users already have (Bode plots, norms,
step responses). python-control is an optional dependency
(``pip install drake_sparse[control]``); scipy is always there.
"""

from collections.abc import Sequence
from typing import Any

import numpy as np

from drake_sparse.common.errors import InvalidArgumentError
from drake_sparse.common.spec import validate_actuators
from drake_sparse.model.lpv import AffineLpvModel, with_control_weight

__all__ = [
    "closed_loop_statespace",
    "lti_from_statespace",
    "model_statespace",
]


def _matrices(sys):
    """(A, B, C, D, input labels, output labels) of a continuous system."""
    mod = type(sys).__module__
    if mod.startswith("control"):
        if not sys.isctime(strict=False):
            raise InvalidArgumentError(
                f"sys must be continuous-time, got dt = {sys.dt}"
            )
        return (sys.A, sys.B, sys.C, sys.D, list(sys.input_labels),
                list(sys.output_labels))
    if mod.startswith("scipy.signal"):
        if getattr(sys, "dt", None) is not None:
            raise InvalidArgumentError(
                f"sys must be continuous-time, got dt = {sys.dt}"
            )
        A, B, C, D = (np.atleast_2d(np.asarray(M, dtype=float))
                      for M in (sys.A, sys.B, sys.C, sys.D))
        return A, B, C, D, None, None
    raise InvalidArgumentError(
        "sys must be a control.StateSpace or scipy.signal.StateSpace, got "
        f"{type(sys).__name__}"
    )


def _indices(name, value, size, labels):
    """0-based indices from ints or (python-control) signal labels."""
    if isinstance(value, str | int | np.integer):
        value = [value]
    if not isinstance(value, Sequence | np.ndarray):
        raise InvalidArgumentError(
            f"{name} must be a list of indices or labels"
        )
    out = []
    for v in value:
        if isinstance(v, str):
            if labels is None or v not in labels:
                raise InvalidArgumentError(
                    f"{name}: no signal named {v!r} (labels: {labels})"
                )
            out.append(labels.index(v))
        elif isinstance(v, int | np.integer) and not isinstance(v, bool):
            if not 0 <= v < size:
                raise InvalidArgumentError(
                    f"{name}: index {v} out of range (0..{size - 1})"
                )
            out.append(int(v))
        else:
            raise InvalidArgumentError(
                f"{name}: {v!r} is not an index or a label"
            )
    # In range by now: this checks for repeated entries, in one wording.
    return validate_actuators(out, size, name=name, sort=False)


def lti_from_statespace(
    sys: Any,
    *,
    actuation: Sequence[int | str],
    disturbance: Sequence[int | str],
    performance: Sequence[int | str] | None = None,
    control_weight: float | None = None,
    name: str = "",
) -> AffineLpvModel:
    """An LTI model from a ``control.StateSpace`` or scipy ``StateSpace``.

    Parameters
    ----------
    sys : control.StateSpace or scipy.signal.StateSpace
        Continuous-time ``dx/dt = A x + B v``, ``y = C x + D v``.
    actuation : sequence of int or str
        The inputs that are candidate actuators ``u`` (indices, or
        python-control input labels), in the order of the model's columns.
    disturbance : sequence of int or str
        The disturbance inputs ``w``. Inputs in neither list are dropped
        (held at zero); the two lists must not overlap.
    performance : sequence of int or str, optional
        The outputs that are ``z`` (default: all outputs).
    control_weight : float, optional
        When given, ``control_weight * u`` is appended to ``z`` (rows of
        ``Du``), the usual way to make the design pay for control effort.
    name : str, optional
        The model's name (default: the system's name, if any).

    Returns
    -------
    AffineLpvModel
        With ``num_params = 0``.

    Raises
    ------
    ValueError
        Naming the argument, for a discrete-time system, bad or overlapping
        indices, or an unknown label.

    Examples
    --------
    >>> import scipy.signal
    >>> sys = scipy.signal.StateSpace([[-1.0]], [[1.0, 2.0]], [[1.0]],
    ...                               [[0.0, 0.0]])
    >>> m = lti_from_statespace(sys, actuation=[1], disturbance=[0],
    ...                         control_weight=0.1)
    >>> m.Bu[0], m.Du[0]
    (array([[2.]]), array([[0. ],
           [0.1]]))
    """
    A, B, C, D, in_labels, out_labels = _matrices(sys)
    A, B, C, D = (np.array(M, dtype=float) for M in (A, B, C, D))
    iu = _indices("actuation", actuation, B.shape[1], in_labels)
    iw = _indices("disturbance", disturbance, B.shape[1], in_labels)
    both = sorted(set(iu) & set(iw))
    if both:
        raise InvalidArgumentError(
            f"input {both[0]} is in both actuation and disturbance"
        )
    if not iu:
        raise InvalidArgumentError("actuation must name at least one input")
    iz = (list(range(C.shape[0])) if performance is None
          else _indices("performance", performance, C.shape[0], out_labels))
    Cz, Du, Dw = C[iz], D[iz][:, iu], D[iz][:, iw]
    Cz, Du, Dw = with_control_weight(Cz, Du, Dw, control_weight)
    if not name:
        name = str(getattr(sys, "name", "") or "")
    return AffineLpvModel(
        A=A, Bu=B[:, iu], Bw=B[:, iw], Cz=Cz, Du=Du, Dw=Dw, name=name
    )


def _output(A, B, C, D, inputs, outputs, library, name):
    if library == "scipy":
        import scipy.signal

        return scipy.signal.StateSpace(A, B, C, D)
    if library != "control":
        raise InvalidArgumentError(
            f"library must be 'control' or 'scipy', got {library!r}"
        )
    import control

    return control.ss(A, B, C, D, inputs=inputs, outputs=outputs,
                      name=name or None)


def model_statespace(
    model: AffineLpvModel,
    rho: Sequence[float] = (),
    *,
    library: str = "control",
) -> Any:
    """The open-loop model frozen at ``rho``: inputs ``[u; w]``, output z.

    Parameters
    ----------
    model : AffineLpvModel
    rho : array_like, shape (num_params,)
        Where to freeze it (empty for an LTI model).
    library : {"control", "scipy"}
        Return a ``control.StateSpace`` (inputs ``u0..``, ``w0..``, outputs
        ``z0..``) or a ``scipy.signal.StateSpace``.
    """
    f = model.evaluate(rho)
    labels = ([f"u{i}" for i in range(model.nu)]
              + [f"w{i}" for i in range(model.nw)])
    return _output(
        f.A, np.hstack([f.Bu, f.Bw]), f.Cz, np.hstack([f.Du, f.Dw]),
        labels, [f"z{i}" for i in range(model.nz)], library, model.name,
    )


def closed_loop_statespace(
    design: Any,
    rho: Sequence[float] = (),
    *,
    include_control: bool = False,
    library: str = "control",
) -> Any:
    """A design's closed loop ``w -> z`` at a frozen ``rho``.

    With ``u = K(rho) x`` the loop is ``dx/dt = (A + Bu K) x + Bw w``,
    ``z = (Cz + Du K) x + Dw w`` (the paper's Eq. (2)), with every matrix
    and ``K`` taken at the same frozen ``rho``.

    Parameters
    ----------
    design : SparseDesign
        Anything with ``model`` and ``gain(rho)``.
    rho : array_like, shape (num_params,)
        The frozen parameter (empty for an LTI model).
    include_control : bool, optional
        Append the outputs ``u = K x`` (labels ``u0..``) after ``z``, so
        that ``||w -> u_i||_H2`` can be read too.
    library : {"control", "scipy"}

    Returns
    -------
    control.StateSpace or scipy.signal.StateSpace
        Inputs ``w0..``, outputs ``z0..`` (then ``u0..``).
    """
    model = design.model
    r = model.check_rho(rho)
    K = np.asarray(design.gain(r), dtype=float)
    A, Bw, C, Dw = model.evaluate(r).closed_loop(K)
    outputs = [f"z{i}" for i in range(model.nz)]
    if include_control:
        C = np.vstack([C, K])
        Dw = np.vstack([Dw, np.zeros((model.nu, model.nw))])
        outputs += [f"u{i}" for i in range(model.nu)]
    return _output(A, Bw, C, Dw, [f"w{i}" for i in range(model.nw)],
                   outputs, library, f"{model.name}_closed_loop")
