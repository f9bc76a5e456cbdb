"""The result of a sparse-actuation design and its JSON file.

A :class:`SparseDesign` holds everything needed to use and to re-check a
design: the plant (:class:`~drake_sparse.lpv.AffineLpvModel`), the LMI
variables ``X``, ``W``, ``Gamma`` (and ``Z`` for H2), the active actuators,
the reweighting history and the certificate of
:func:`drake_sparse.certify.certify_design`. The gain is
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
    ``parameter_names``, ``name``.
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
    data; certificates written before ``checks`` and ``fingerprints`` were
    kept are still read (and re-run on load).
``formulation``
    ``"vertices"`` or ``"multiplier"``: the LMI formulation of the solve
    (absent in older files: ``"vertices"``).
``multipliers``
    null, or for ``"multiplier"`` what its box certificate re-evaluates
    (:func:`drake_sparse.certify_box.box_lmi_eigenvalues`): ``center``,
    ``half_width``, the factors ``L``, ``R``, ``V``, ``W_c``,
    ``eliminated`` and ``lmis`` (each with its multipliers ``S``).

To verify a design without this package: rebuild the matrices of ``model``
at each vertex of the box ``[rho_lower, rho_upper]``, evaluate the LMIs of
Theorem 1 or 2 with ``X``, ``W(rho)``, ``gammas`` (and ``Z``), or close the
loop with ``K(rho)`` and compute the norms.
"""

import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drake_sparse.certify import Certificate, is_full_accuracy_status
from drake_sparse.codec import decode, encode
from drake_sparse.design_checks import (
    DesignFileError,
    ModelMismatchError,
    as_array,
    check_certificate,
    check_model_matches,
    check_numbers,
)
from drake_sparse.design_checks import recertify as _recertify
from drake_sparse.lpv import AffineLpvModel
from drake_sparse.spec import NORMS, validate_norm

__all__ = [
    "DESIGN_FORMAT",
    "DESIGN_VERSION",
    "DesignFileError",
    "ModelMismatchError",
    "ReweightIteration",
    "SparseDesign",
]

#: Value of the ``format`` key of a design file.
DESIGN_FORMAT = "drake_sparse.SparseDesign"
#: Value of the ``version`` key of a design file.
DESIGN_VERSION = 1

_STAGES = ("reweight", "final", "restore")


def _umask():
    """The process umask (read by setting and restoring it)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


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

    def to_dict(self):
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
    def from_dict(cls, d):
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
        The result of :func:`drake_sparse.certify.certify_design`.
    formulation : str
        The LMI formulation the design came from, ``"vertices"`` or
        ``"multiplier"`` (:mod:`drake_sparse.formulations`).
    multipliers : dict or None
        For ``"multiplier"``: the multipliers and factors its box
        certificate re-evaluates (``LmiSolution.multipliers``).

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

    def __post_init__(self):
        if not isinstance(self.model, AffineLpvModel):
            raise ValueError(
                "model must be an AffineLpvModel, got "
                f"{type(self.model).__name__}"
            )
        validate_norm(self.norm)
        self.gamma0 = float(self.gamma0)
        if not (math.isfinite(self.gamma0) and self.gamma0 > 0):
            raise ValueError(
                f"gamma0 must be positive and finite, got {self.gamma0}"
            )
        # gamma_ub = inf means "no bound" (written "inf" in the file).
        self.gamma_ub = float(self.gamma_ub)
        if not self.gamma_ub > 0:
            raise ValueError(f"gamma_ub must be positive, got {self.gamma_ub}")
        m = self.model
        nx, nu, nz, p = m.nx, m.nu, m.nz, m.num_params
        self.scheduled = bool(self.scheduled)
        self.X = as_array("X", self.X, (nx, nx))
        self.W = as_array("W", self.W, ndim=3)
        # A scheduled design on a model whose matrices do not depend on rho
        # may carry one slice (the synthesis drops the unused W_j).
        if not self.scheduled or p == 0:
            allowed = (1,)
        else:
            allowed = (1, 1 + p) if m.is_lti else (1 + p,)
        if self.W.shape[1:] != (nu, nx) or self.W.shape[0] not in allowed:
            raise ValueError(
                f"W must have shape ({' or '.join(map(str, allowed))}, {nu}, "
                f"{nx}) for a {'scheduled' if self.scheduled else 'constant'}"
                f" gain on a model with {p} parameters, got {self.W.shape}"
            )
        self.gammas = as_array("gammas", self.gammas, (nu,))
        if self.Z is not None:
            self.Z = as_array("Z", self.Z, (nz, nz))
        elif self.norm == "h2":
            raise ValueError('Z is required for norm="h2" (Theorem 2)')
        try:
            act = sorted(int(i) for i in self.actuators)
        except (TypeError, ValueError):
            raise ValueError(
                f"actuators must be 0-based ints, got {self.actuators!r}"
            ) from None
        if any(i < 0 or i >= nu for i in act) or len(set(act)) != len(act):
            raise ValueError(
                f"actuators must be distinct 0-based indices below nu = {nu}, "
                f"got {act}"
            )
        self.actuators = act
        for i in range(nu):
            if i not in act and np.any(self.W[:, i, :]):
                raise ValueError(
                    f"actuator {i} is not active but its rows of W are not "
                    "exactly zero"
                )
        self.history = list(self.history)
        self.solver_stats = dict(self.solver_stats)
        if self.formulation not in ("vertices", "multiplier"):
            raise ValueError(
                "formulation must be 'vertices' or 'multiplier', got "
                f"{self.formulation!r}"
            )
        if self.multipliers is not None and not isinstance(
                self.multipliers, dict):
            raise ValueError("multipliers must be a dict or None")
        if self.certificate is not None and not isinstance(
            self.certificate, Certificate
        ):
            raise ValueError(
                "certificate must be a Certificate or None, got "
                f"{type(self.certificate).__name__}"
            )

    @property
    def pruned(self):
        """The actuators not in the design (sorted, 0-based)."""
        return [i for i in range(self.model.nu) if i not in self.actuators]

    def gain_coefficients(self):
        """The gain's coefficients ``[K_0, K_1, ..., K_p]``, ``K_j = W_j X^-1``.

        Returns
        -------
        numpy.ndarray, shape (1 + p, nu, nx) or (1, nu, nx)
            ``K(rho) = K_0 + sum_j rho_j K_j`` (one slice for a constant
            gain); rows of pruned actuators exactly zero.
        """
        # X is symmetric: W_j X^-1 = (X^-1 W_j^T)^T.
        K = np.stack([np.linalg.solve(self.X, Wj.T).T for Wj in self.W])
        K[:, self.pruned, :] = 0.0
        return K

    def gain(self, rho=()):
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
        K = self.gain_coefficients()
        if K.shape[0] == 1:
            if np.size(rho):
                self.model.check_rho(rho)
            return K[0]
        r = self.model.check_rho(rho)
        return K[0] + np.tensordot(r, K[1:], axes=1)

    # ------------------------------------------------------------ JSON --

    def to_dict(self):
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
            "gain_coefficients": self.gain_coefficients().tolist(),
            "model": self.model.to_dict(),
            "history": [h.to_dict() for h in self.history],
            "solver_stats": encode(self.solver_stats),
            "certificate": (
                None if self.certificate is None
                else self.certificate.to_dict()
            ),
            "formulation": self.formulation,
            "multipliers": encode(self.multipliers),
        }

    @classmethod
    def from_dict(cls, d, *, recertify=False, allow_uncertified=False):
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
        certification is refused. A certificate without fingerprints
        (written by an earlier version) is re-run instead, as with
        ``recertify=True``.

        Parameters
        ----------
        d : dict
            As written by :meth:`to_dict`.
        recertify : bool
            Also re-run :func:`~drake_sparse.certify.certify_design` on the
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
        if not isinstance(d, dict):
            raise DesignFileError(
                f"a design must be a JSON object, got {type(d).__name__}"
            )
        required = ("format", "version", "norm", "gamma0", "gamma_ub",
                    "scheduled", "actuators", "gammas", "X", "W", "Z",
                    "gain_coefficients", "model")
        missing = [k for k in required if k not in d]
        if missing:
            raise DesignFileError(f"missing keys {missing}")
        if d["format"] != DESIGN_FORMAT:
            raise DesignFileError(
                f"key 'format': expected {DESIGN_FORMAT!r}, got "
                f"{d['format']!r}"
            )
        if d["version"] != DESIGN_VERSION or isinstance(d["version"], bool):
            raise DesignFileError(
                f"key 'version': this reader understands version "
                f"{DESIGN_VERSION}, got {d['version']!r}"
            )
        if d["norm"] not in NORMS:
            raise DesignFileError(
                f"key 'norm': must be one of {NORMS}, got {d['norm']!r}"
            )
        for key in ("gamma0", "gamma_ub"):
            v = decode(d[key])
            finite = key == "gamma0"
            if isinstance(v, bool) or not isinstance(v, int | float) or not (
                v > 0 and (math.isfinite(v) or not finite)
            ):
                what = "finite number" if finite else 'number or "inf"'
                raise DesignFileError(
                    f"key {key!r}: must be a positive {what}, got {d[key]!r}"
                )
        if not isinstance(d["scheduled"], bool):
            raise DesignFileError(
                f"key 'scheduled': must be true or false, got "
                f"{d['scheduled']!r}"
            )
        act = d["actuators"]
        if not isinstance(act, list) or not all(
            isinstance(i, int) and not isinstance(i, bool) for i in act
        ):
            raise DesignFileError(
                f"key 'actuators': must be a list of 0-based ints, got {act!r}"
            )
        if not isinstance(d["model"], dict):
            raise DesignFileError("key 'model': must be an object")
        try:
            model = AffineLpvModel.from_dict(d["model"])
        except KeyError as e:
            raise DesignFileError(f"key 'model': missing key {e}") from None
        except (TypeError, ValueError) as e:
            raise DesignFileError(f"key 'model': {e}") from None
        nx, nu, nz = model.nx, model.nu, model.nz
        X = as_array("X", d["X"], (nx, nx))
        W = as_array("W", d["W"], ndim=3)
        gammas = as_array("gammas", d["gammas"], (nu,))
        Z = None if d["Z"] is None else as_array("Z", d["Z"], (nz, nz))
        for i in range(nu):
            if i not in act and W.ndim == 3 and W.shape[1] == nu and np.any(
                W[:, i, :]
            ):
                raise DesignFileError(
                    f"key 'W': actuator {i} is pruned (not in 'actuators') "
                    "but its rows of W are not exactly zero"
                )
        history = d.get("history", [])
        if not isinstance(history, list):
            raise DesignFileError("key 'history': must be a list")
        try:
            history = [ReweightIteration.from_dict(h) for h in history]
        except DesignFileError as e:
            raise DesignFileError(f"key 'history': {e}") from None
        stats = d.get("solver_stats", {})
        if not isinstance(stats, dict):
            raise DesignFileError("key 'solver_stats': must be an object")
        cert = d.get("certificate")
        if cert is not None:
            try:
                cert = Certificate.from_dict(cert)
            except (TypeError, ValueError) as e:
                raise DesignFileError(f"key 'certificate': {e}") from None
        try:
            design = cls(
                norm=d["norm"],
                gamma0=d["gamma0"],
                gamma_ub=decode(d["gamma_ub"]),
                actuators=act,
                gammas=gammas,
                X=X,
                W=W,
                Z=Z,
                model=model,
                scheduled=d["scheduled"],
                history=history,
                solver_stats=decode(stats),
                certificate=cert,
                formulation=d.get("formulation", "vertices"),
                multipliers=decode(d.get("multipliers")),
            )
        except DesignFileError:
            raise
        except ValueError as e:
            raise DesignFileError(str(e)) from None
        check_numbers(design, d)
        check_certificate(design, allow_uncertified=allow_uncertified)
        cert = design.certificate
        if recertify or (cert is not None and not cert.fingerprints):
            # A certificate without fingerprints (written before they were
            # kept) cannot show that the data it checked is this data.
            design.certificate = _recertify(design)
        return design

    def save(self, path):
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
        path = Path(path)
        text = json.dumps(self.to_dict(), indent=1, allow_nan=False)
        fd, tmp = tempfile.mkstemp(
            prefix=f".{path.name}.", suffix=".tmp", dir=path.parent
        )
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(text)
                f.write("\n")
                f.flush()
                os.fsync(f.fileno())
            # mkstemp creates the file 0600; give it the usual mode.
            os.chmod(tmp, 0o666 & ~_umask())
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
        return path

    @classmethod
    def load(cls, path, *, recertify=False, allow_uncertified=False):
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
        if path.is_dir():
            raise DesignFileError(f"design file {path}: is a directory")
        raw = path.read_bytes()
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as e:
            raise DesignFileError(
                f"design file {path}: not UTF-8 text (byte "
                f"0x{raw[e.start]:02x} at offset {e.start}); a design file "
                "is JSON written by SparseDesign.save"
            ) from None

        def no_constants(name):
            raise ValueError(f"{name} is not strict JSON")

        try:
            d = json.loads(text, parse_constant=no_constants)
        except ValueError as e:
            # json.JSONDecodeError's message has line and column.
            msg = str(e).splitlines()[0] if str(e) else type(e).__name__
            raise DesignFileError(
                f"design file {path}: not valid JSON ({msg})"
            ) from None
        try:
            return cls.from_dict(d, recertify=recertify,
                                 allow_uncertified=allow_uncertified)
        except DesignFileError as e:
            raise DesignFileError(f"design file {path}: {e}") from None

    def check_model(self, model, *, rtol=1e-6, atol=1e-9,
                    matrices=("A", "Bu", "Bw", "Cz", "Du", "Dw"), box=True):
        """Raises unless ``model`` is this design's model, up to rounding.

        See :func:`drake_sparse.design_checks.check_model_matches` (this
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

    def summary(self):
        """A plain-text table of the design and its certificate.

        Returns
        -------
        str
        """
        m = self.model
        label = {"hinf": "H-infinity", "h2": "H2"}[self.norm]
        kind = "scheduled K(rho)" if self.W.shape[0] > 1 else "constant K"
        lines = [
            f"Sparse actuation design: {label}, {kind}, model "
            f"{m.name or '(unnamed)'} (nx={m.nx}, nu={m.nu}, "
            f"p={m.num_params})",
            f"  gamma0           {self.gamma0:.6g}",
            f"  gamma_ub         {self.gamma_ub:.6g}   "
            f"(sqrt = {math.sqrt(self.gamma_ub):.6g})",
            f"  active           {self.actuators} ({len(self.actuators)} of "
            f"{m.nu})",
        ]
        cert = self.certificate
        h2 = cert.margins.get("actuator_h2_norm") if cert else None
        lines.append("")
        lines.append(
            f"  {'actuator':>8}  {'active':>6}  {'gamma_i':>12}  "
            f"{'sqrt(gamma_i)':>13}  {'worst ||w->u_i||_H2':>19}"
        )
        for i in range(m.nu):
            worst = "" if h2 is None else f"{h2[i]:.6g}"
            lines.append(
                f"  {i:>8}  {'yes' if i in self.actuators else 'no':>6}  "
                f"{self.gammas[i]:>12.6g}  "
                f"{math.sqrt(max(self.gammas[i], 0.0)):>13.6g}  {worst:>19}"
            )
        lines.append("")
        if cert is None:
            lines.append("Certificate: none (not certified)")
        else:
            mg = cert.margins
            lines.append(
                f"Certificate: {'PASSED' if cert.passed else 'FAILED'} "
                f"({mg.get('num_points', 0)} frozen rho: "
                f"{mg.get('num_vertices', 0)} vertices + "
                f"{mg.get('num_samples', 0)} samples)"
            )
            if cert.checks:
                failed = sum(1 for c in cert.checks if not c["passed"])
                lines.append(
                    f"  checks: {cert.num_strict} passed strictly, "
                    f"{cert.num_within_tolerance} only within tolerance, "
                    f"{failed} failed"
                )
                for c in cert.checks:
                    if c["passed"] and not c["strict"]:
                        lines.append(
                            f"  WITHIN TOLERANCE: {c['name']} = "
                            f"{c['value']:.9g}, required {c['relation']} "
                            f"{c['threshold']:.9g} (tolerance "
                            f"{c['tolerance']:.3e}; not strict at "
                            f"{c['num_not_strict']} of {c['num_points']} "
                            "points)"
                        )
            status = cert.solver_status
            if status is None:
                status = self.solver_stats.get("status")
            if status is not None:
                mark = (
                    "" if is_full_accuracy_status(status)
                    else "   [!] not a full-accuracy solve (the checks "
                    "do not use the solver)"
                )
                lines.append(f"  solver status (final solve): {status}{mark}")
            for fam, v in mg.get("lmi_max_eigenvalue", {}).items():
                lines.append(f"  LMI {fam:<22} max eigenvalue {v:.3e}")
            for key, text in (
                ("min_eig_X", "min eig X"),
                ("max_closed_loop_real_part", "max Re eig(A + Bu K)"),
                ("performance_norm", f"worst {label} norm w->z"),
                ("performance_ratio", "  / gamma0"),
                ("max_gamma_over_ub", "max gamma_i / gamma_ub"),
            ):
                v = mg.get(key)
                if v is not None:
                    lines.append(f"  {text:<26} {v:.6g}")
            for f in cert.failures:
                lines.append(f"  FAILURE: {f}")
        if self.history:
            total = sum(h.solve_time for h in self.history)
            lines.append(
                f"Reweighting: {len(self.history)} LMI solves, total solve "
                f"time {total:.3g} s"
            )
        for key in ("solver", "converged", "stop_reason", "wall_time"):
            if key in self.solver_stats:
                v = self.solver_stats[key]
                text = f"{v:.3g} s" if key == "wall_time" else f"{v}"
                lines.append(f"  {key:<26} {text}")
        return "\n".join(lines)
