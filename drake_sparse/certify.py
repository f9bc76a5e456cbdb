"""Independent certificate of a sparse-actuation design.

This is the "check" stage of the pipeline. Given a design ``(X, W, Gamma,
Z)`` for an :class:`~drake_sparse.lpv.AffineLpvModel`, it verifies, with
numpy and scipy only (it never calls the LMI solver or
``drake_sparse.synthesis``):

(a) the LMIs of Theorem 1 (H-infinity) or Theorem 2 (H2) in their full,
    un-reduced form, with ``He(M) = M + M^T``, at every vertex of the
    parameter box (and, for information and for models whose LMIs are not
    affine in rho, at random interior points), and ``X > 0``;
(b) the closed-loop eigenvalues of ``A(rho) + Bu(rho) K(rho)``,
    ``K(rho) = W(rho) X^-1``, at every vertex and at random frozen rho;
(c) the closed-loop norms at the same frozen rho, computed from the
    state-space matrices by :func:`hinf_norm` (Hamiltonian bisection) and
    :func:`h2_norm` (Lyapunov equation): ``||G_{w->z}|| <= gamma0`` and
    ``||G_{w->u_i}||_H2 <= sqrt(gamma_i)`` for every active actuator, and
    the gain rows of pruned actuators exactly zero.

Frozen-rho norms are necessary conditions only (a gain-scheduled system with
a time-varying rho is not a family of LTI systems); the LMIs with one
constant ``X`` are what certify the time-varying case. Checking both catches
an LMI transcribed wrongly (a sign, a transpose, a missing term: the norms
then disagree with the bounds) as well as a solver that returns an
infeasible point. (The paper's ``sym`` with a factor 1/2 in place of ``He``
is not wrong in this sense, only conservative: with it the same design
meets ``gamma0 / 2`` in H-infinity.)

Tolerances (all relative, defaults in :data:`DEFAULT_TOLERANCES`):

- ``lmi_rtol = 1e-7``: an LMI ``L < 0`` passes when
  ``lambda_max(L) <= lmi_rtol * scale`` (scale below). An interior-point
  solver returns points whose active constraints sit on the boundary up to
  its feasibility tolerance (about 1e-8 relative for Clarabel), so asking
  for a strictly negative eigenvalue would reject correct optimal solutions
  of a solver that imposes no margin; 1e-7 is ten times that tolerance and
  far below any error that matters.
- ``norm_rtol = 1e-6``: a norm passes when ``norm <= bound * (1 + 1e-6)``.
  The H-infinity norm is an upper bound accurate to ``hinf_rtol = 1e-8``;
  1e-6 leaves room for that and for optimal solutions whose norm bound is
  tight, while any real violation of a bound is many orders larger.
- ``lmi_rtol`` is relative to the size of the terms of each LMI: its
  spectral norm (and that of ``He(A X + Bu W)``) for the performance LMI,
  ``||He(A X + Bu W)|| + ||Bw Bw^T||`` for the Gramian bound (which can be
  tight, with a matrix near zero), the block's norm for the per-actuator
  LMIs.
- ``stability_rtol = 1e-9``: the closed loop passes when
  ``max Re(eig(Acl)) < -1e-9 ||Acl||_2`` (an undamped mode left alone can
  come out of ``eigvals`` with real part -1e-17).
- ``X > 0`` is checked strictly (``min eig(X) > 0``).
"""

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from drake_sparse.codec import decode, encode
from drake_sparse.lpv import AffineLpvModel

__all__ = [
    "Certificate",
    "DEFAULT_TOLERANCES",
    "certify_design",
    "h2_norm",
    "hinf_norm",
]

NORMS = ("hinf", "h2")

# Compatibility only: drake_sparse/study.py still imports certify._encode;
# delete once it imports drake_sparse.codec.encode (the public codec).
_encode = encode

#: Default tolerances of :func:`certify_design` (see the module docstring).
DEFAULT_TOLERANCES = {
    "lmi_rtol": 1e-7,
    "norm_rtol": 1e-6,
    "hinf_rtol": 1e-8,
    "symmetry_rtol": 1e-9,
    "stability_rtol": 1e-9,
}


# ----------------------------------------------------------------- norms --


def _state_space(A, B, C, D):
    """Validates (A, B, C, D) and returns float arrays (D zero if None)."""
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    C = np.asarray(C, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"A must be a square matrix, got shape {A.shape}")
    n = A.shape[0]
    if B.ndim != 2 or B.shape[0] != n:
        raise ValueError(
            f"B must have shape ({n}, m) to match A, got {B.shape}"
        )
    if C.ndim != 2 or C.shape[1] != n:
        raise ValueError(
            f"C must have shape (p, {n}) to match A, got {C.shape}"
        )
    if D is None:
        D = np.zeros((C.shape[0], B.shape[1]))
    D = np.asarray(D, dtype=float)
    if D.shape != (C.shape[0], B.shape[1]):
        raise ValueError(
            f"D must have shape {(C.shape[0], B.shape[1])} to match C and "
            f"B, got {D.shape}"
        )
    for name, M in (("A", A), ("B", B), ("C", C), ("D", D)):
        if not np.all(np.isfinite(M)):
            raise ValueError(f"{name} has non-finite entries")
    return A, B, C, D


def _is_hurwitz(A):
    return A.shape[0] == 0 or np.max(np.linalg.eigvals(A).real) < 0.0


def _sigma_max(A, B, C, D, omega):
    """Largest singular value of G(j omega) = C (j omega I - A)^-1 B + D."""
    n = A.shape[0]
    if n == 0:
        G = D
    else:
        G = C @ np.linalg.solve(1j * omega * np.eye(n) - A, B) + D
    if G.size == 0:
        return 0.0
    return float(np.linalg.norm(G, 2))


def _is_zero_system(A, B, C, D):
    """True when G(s) is identically zero (all Markov parameters vanish)."""
    if np.any(D):
        return False
    M = B
    for _ in range(A.shape[0]):
        if np.any(C @ M):
            return False
        M = A @ M
    return True


def hinf_norm(A, B, C, D=None, *, rtol=1e-6):
    """H-infinity norm of ``G(s) = C (sI - A)^-1 B + D``.

    Bisection on gamma with the Hamiltonian test of Boyd, Balakrishnan and
    Kabamba (1989): for ``gamma > sigma_max(D)``, ``gamma`` is above the norm
    iff the Hamiltonian

    ``[[A + B R^-1 D^T C, B R^-1 B^T], [-C^T (I + D R^-1 D^T) C,
    -(A + B R^-1 D^T C)^T]]``, ``R = gamma^2 I - D^T D``,

    has no eigenvalue on the imaginary axis. Lower bounds are never taken
    from the test alone: each candidate frequency (imaginary part of a
    near-axis eigenvalue, and the midpoints between consecutive ones, as in
    Boyd and Balakrishnan's quadratically convergent step) is checked by
    evaluating ``sigma_max(G(j omega))``, so the lower bound is always an
    attained value.

    Parameters
    ----------
    A, B, C : array_like
        Shapes ``(n, n)``, ``(n, m)``, ``(p, n)``.
    D : array_like, shape (p, m), optional
        Zero when omitted.
    rtol : float, optional
        Relative accuracy: the returned value ``hi`` and the attained lower
        bound ``lo`` satisfy ``lo <= ||G|| <= hi`` and
        ``hi - lo <= rtol * hi``.

    Returns
    -------
    float
        The upper bound ``hi`` (conservative for certification); ``inf``
        when ``A`` is not Hurwitz (internal stability is required); ``0``
        when ``G`` is identically zero.

    Raises
    ------
    ValueError
        For mismatched shapes, non-finite entries, or ``rtol`` not in
        ``(0, 1)``.

    Examples
    --------
    >>> round(hinf_norm([[-2.0]], [[1.0]], [[1.0]]), 6)  # 1/(s+2)
    0.5
    """
    A, B, C, D = _state_space(A, B, C, D)
    if not (0.0 < rtol < 1.0):
        raise ValueError(f"rtol must be in (0, 1), got {rtol}")
    if not _is_hurwitz(A):
        return math.inf
    if B.shape[1] == 0 or C.shape[0] == 0 or _is_zero_system(A, B, C, D):
        return 0.0
    n = A.shape[0]
    sigma = lambda w: _sigma_max(A, B, C, D, w)  # noqa: E731
    lo = float(np.linalg.norm(D, 2)) if D.size else 0.0
    if n:
        # Starting frequencies: zero, the modes' frequencies and magnitudes,
        # and a log grid over their range (so that lo > 0 for G != 0).
        lam = np.linalg.eigvals(A)
        mags = np.abs(lam)
        w0 = [0.0, *np.abs(lam.imag), *mags]
        span = mags[mags > 0]
        if span.size:
            w0 += list(np.logspace(np.log10(span.min()) - 2,
                                   np.log10(span.max()) + 2, 25))
        lo = max(lo, *(sigma(w) for w in w0))
    if n == 0:
        return lo
    DtD = D.T @ D
    Im = np.eye(B.shape[1])
    Ip = np.eye(C.shape[0])

    def below_norm(gamma):
        """(True, lower bound) if gamma < ||G|| is proved, else (False, _)."""
        R = gamma**2 * Im - DtD
        Rinv_Dt_C = np.linalg.solve(R, D.T @ C)
        Rinv_Bt = np.linalg.solve(R, B.T)
        F = A + B @ Rinv_Dt_C
        H = np.block([
            [F, B @ Rinv_Bt],
            [-C.T @ (Ip + D @ np.linalg.solve(R, D.T)) @ C, -F.T],
        ])
        eig = np.linalg.eigvals(H)
        scale = max(np.linalg.norm(H, 1), np.finfo(float).tiny)
        # Generous detection is safe: a candidate only counts once
        # sigma_max(G(j omega)) >= gamma is verified at its frequency.
        near = eig[np.abs(eig.real) <= 1e-6 * scale]
        freqs = np.unique(np.abs(near.imag))
        if freqs.size == 0:
            return False, lo
        cands = list(freqs)
        cands += list(0.5 * (freqs[1:] + freqs[:-1]))
        best = max(sigma(w) for w in cands)
        return best >= gamma, best

    hi = 2.0 * lo
    while True:
        is_below, best = below_norm(hi)
        if not is_below:
            break
        lo = max(lo, best)
        hi = 2.0 * max(hi, lo)
    while hi - lo > rtol * hi:
        gamma = math.sqrt(lo * hi)
        is_below, best = below_norm(gamma)
        if is_below:
            lo = max(lo, best)
        else:
            hi = gamma
    # lo is an attained value: never report less.
    return float(max(hi, lo))


def h2_norm(A, B, C, D=None):
    """H2 norm of ``G(s) = C (sI - A)^-1 B + D``.

    ``||G||_2^2 = tr(C P C^T)`` with the controllability Gramian ``P``,
    ``A P + P A^T + B B^T = 0`` (solved by
    ``scipy.linalg.solve_continuous_lyapunov``).

    Parameters
    ----------
    A, B, C : array_like
        Shapes ``(n, n)``, ``(n, m)``, ``(p, n)``.
    D : array_like, shape (p, m), optional
        Zero when omitted.

    Returns
    -------
    float
        ``inf`` when ``A`` is not Hurwitz or ``D`` is not exactly zero.

    Raises
    ------
    ValueError
        For mismatched shapes or non-finite entries.

    Examples
    --------
    >>> round(h2_norm([[-2.0]], [[1.0]], [[1.0]]) ** 2, 6)  # 1/(2 a)
    0.25
    """
    A, B, C, D = _state_space(A, B, C, D)
    if np.any(D) or not _is_hurwitz(A):
        return math.inf
    if A.shape[0] == 0:
        return 0.0
    P = scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)
    return float(math.sqrt(max(0.0, float(np.trace(C @ P @ C.T)))))


# ----------------------------------------------------------- certificate --


@dataclass
class Certificate:
    """The outcome of :func:`certify_design`.

    Attributes
    ----------
    passed : bool
        True when every check passed.
    failures : list of str
        One human-readable line per failed check (empty when passed).
    margins : dict
        Measured margins (JSON-ready except for non-finite floats):

        - ``lmi_max_eigenvalue``: ``{family: float}``, the largest
          eigenvalue of each LMI family, worst over the vertices. Families:
          ``bounded_real`` (Theorem 1's first LMI) or ``h2_output``
          (Theorem 2's ``[[-Z, Cz X + Du W], [*, -X]]``), ``gramian``
          (``He(A X + Bu W) + Bw Bw^T``), ``actuator`` (the blocks
          ``[[-gamma_i, row_i(W)], [*, -X]]`` of the active actuators) and,
          for H2, ``trace`` (``tr(Z) - gamma0^2``).
        - ``lmi_max_eigenvalue_samples``: the same at the interior samples.
        - ``lmi_relative_max_eigenvalue``: ``{family: float}``, the worst
          ``lambda_max(L) / scale`` over all points (what ``lmi_rtol`` is
          applied to; the scales are in the module docstring).
        - ``lmi_actuator_max_eigenvalue``: list (nu), per actuator, worst
          over all points (None for pruned actuators).
        - ``min_eig_X``, ``max_eig_X``.
        - ``max_closed_loop_real_part``: over all points.
        - ``performance_norm``: the worst closed-loop norm of ``w -> z``
          (H-infinity or H2, as the design), ``performance_ratio`` = that /
          gamma0, ``worst_performance_rho``: where.
        - ``actuator_h2_norm``: list (nu), worst ``||G_{w->u_i}||_H2``;
          ``actuator_h2_ratio``: that / ``sqrt(gamma_i)`` (None for pruned).
        - ``max_gamma_over_ub``: ``max(gamma_i) / gamma_ub`` (None when no
          gamma_ub was given).
        - ``num_vertices``, ``num_samples``, ``num_points``.
    norm : str
        ``"hinf"`` or ``"h2"``.
    gamma0 : float
        The performance bound checked.
    actuators : list of int
        The active (0-based) actuators checked.
    tolerances : dict
        The tolerances used (see the module docstring).
    notes : list of str
        Remarks that are not failures (e.g. LMIs not affine in rho).
    """

    passed: bool
    failures: list[str]
    margins: dict
    norm: str = ""
    gamma0: float = math.nan
    actuators: list[int] = field(default_factory=list)
    tolerances: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def to_dict(self):
        """A JSON-ready dict (non-finite floats written as strings)."""
        return encode({
            "passed": self.passed,
            "failures": list(self.failures),
            "margins": self.margins,
            "norm": self.norm,
            "gamma0": self.gamma0,
            "actuators": list(self.actuators),
            "tolerances": self.tolerances,
            "notes": list(self.notes),
        })

    @classmethod
    def from_dict(cls, d):
        """Inverse of :meth:`to_dict`.

        Raises
        ------
        ValueError
            Naming the missing or malformed key.
        """
        if not isinstance(d, dict):
            raise ValueError(
                f"certificate must be a dict, got {type(d).__name__}"
            )
        for key in ("passed", "failures", "margins"):
            if key not in d:
                raise ValueError(f"certificate is missing the key {key!r}")
        if not isinstance(d["passed"], bool):
            raise ValueError("certificate key 'passed' must be a bool")
        if not isinstance(d["failures"], list) or not all(
            isinstance(s, str) for s in d["failures"]
        ):
            raise ValueError(
                "certificate key 'failures' must be a list of strings"
            )
        if not isinstance(d["margins"], dict):
            raise ValueError("certificate key 'margins' must be a dict")
        d = decode(d)
        return cls(
            passed=d["passed"],
            failures=list(d["failures"]),
            margins=dict(d["margins"]),
            norm=str(d.get("norm", "")),
            gamma0=float(d.get("gamma0", math.nan)),
            actuators=[int(i) for i in d.get("actuators", [])],
            tolerances=dict(d.get("tolerances", {})),
            notes=list(d.get("notes", [])),
        )


def _max_eig(L):
    """(largest eigenvalue, spectral norm) of a symmetric matrix."""
    L = 0.5 * (L + L.T)
    ev = np.linalg.eigvalsh(L)
    return float(ev[-1]), float(max(abs(ev[0]), abs(ev[-1])))


def _norm2(M):
    return float(np.linalg.norm(M, 2)) if M.size else 0.0


def _as_matrix(name, value, shape):
    arr = np.asarray(value, dtype=float)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} has non-finite entries")
    return arr


def _validate_actuators(actuators, nu):
    try:
        act = [int(i) for i in actuators]
    except (TypeError, ValueError):
        raise ValueError(
            f"actuators must be a sequence of 0-based ints, got {actuators!r}"
        ) from None
    if any(i < 0 or i >= nu for i in act):
        raise ValueError(
            f"actuators must be 0-based indices below nu = {nu}, got {act}"
        )
    if len(set(act)) != len(act):
        raise ValueError(f"actuators has repeated entries: {act}")
    return sorted(act)


def _w_at(W, rho):
    """W(rho) = W0 + sum_j rho_j W_j (W constant when W.shape[0] == 1)."""
    if W.shape[0] == 1:
        return W[0]
    return W[0] + np.tensordot(rho, W[1:], axes=1)


def certify_design(
    model,
    *,
    norm,
    gamma0,
    X,
    W,
    gammas,
    Z=None,
    actuators,
    num_samples=64,
    seed=0,
    gamma_ub=None,
    tolerances=None,
):
    """Checks a design against Theorem 1/2 without using the LMI solver.

    Parameters
    ----------
    model : AffineLpvModel
        The plant the design is for (all ``nu`` candidate actuators).
    norm : {"hinf", "h2"}
        The performance norm of the design.
    gamma0 : float
        The performance bound (``||G_{w->z}|| < gamma0``).
    X : array_like, shape (nx, nx)
        The constant Lyapunov matrix.
    W : array_like, shape (1 + p, nu, nx) or (1, nu, nx)
        ``W(rho) = W0 + sum_j rho_j W_j``; one slice means a constant gain.
    gammas : array_like, shape (nu,)
        The per-actuator bounds ``||G_{w->u_i}||_H2^2 < gamma_i``.
    Z : array_like, shape (nz, nz), optional
        Theorem 2's slack; required for ``norm="h2"``, ignored otherwise.
    actuators : sequence of int
        The active (0-based) actuators; every other row of ``W`` must be
        exactly zero.
    num_samples : int, optional
        Random frozen rho inside the box checked besides the vertices
        (``model.sample(num_samples, seed=seed)``); none for an LTI model.
    seed : int, optional
        Seed of those samples.
    gamma_ub : float, optional
        When given, also checks ``gamma_i <= gamma_ub`` (with
        ``norm_rtol``).
    tolerances : dict, optional
        Overrides of :data:`DEFAULT_TOLERANCES`.

    Returns
    -------
    Certificate
        ``passed`` is False when any check fails; ``failures`` says which.

    Raises
    ------
    ValueError
        For malformed input (shapes, unknown norm, missing Z for H2,
        non-finite entries): a design that is merely wrong gives a failed
        certificate, not an exception.
    """
    if not isinstance(model, AffineLpvModel):
        raise ValueError(
            f"model must be an AffineLpvModel, got {type(model).__name__}"
        )
    if norm not in NORMS:
        raise ValueError(f"norm must be one of {NORMS}, got {norm!r}")
    gamma0 = float(gamma0)
    if not (math.isfinite(gamma0) and gamma0 > 0):
        raise ValueError(f"gamma0 must be positive and finite, got {gamma0}")
    tol = dict(DEFAULT_TOLERANCES)
    if tolerances:
        unknown = set(tolerances) - set(tol)
        if unknown:
            raise ValueError(
                f"tolerances has unknown keys {sorted(unknown)}; known: "
                f"{sorted(tol)}"
            )
        tol.update({k: float(v) for k, v in tolerances.items()})
    nx, nu, nz, p = model.nx, model.nu, model.nz, model.num_params
    X = _as_matrix("X", X, (nx, nx))
    W = np.asarray(W, dtype=float)
    if W.ndim != 3 or W.shape[1:] != (nu, nx) or W.shape[0] not in (1, 1 + p):
        raise ValueError(
            f"W must have shape ({1 + p}, {nu}, {nx}) (scheduled) or "
            f"(1, {nu}, {nx}) (constant gain), got {W.shape}"
        )
    if not np.all(np.isfinite(W)):
        raise ValueError("W has non-finite entries")
    gammas = _as_matrix("gammas", np.reshape(gammas, -1), (nu,))
    if norm == "h2":
        if Z is None:
            raise ValueError('Z is required for norm="h2" (Theorem 2)')
        Z = _as_matrix("Z", Z, (nz, nz))
    act = _validate_actuators(actuators, nu)
    pruned = [i for i in range(nu) if i not in act]
    num_samples = int(num_samples)
    if num_samples < 0:
        raise ValueError(f"num_samples must be >= 0, got {num_samples}")
    if gamma_ub is not None:
        gamma_ub = float(gamma_ub)
        if not (math.isfinite(gamma_ub) and gamma_ub > 0):
            raise ValueError(
                f"gamma_ub must be positive and finite, got {gamma_ub}"
            )

    failures, notes = [], []
    lmi_ok = lambda lam, scale: lam <= tol["lmi_rtol"] * scale  # noqa: E731
    norm_ok = lambda v, b: v <= b * (1.0 + tol["norm_rtol"])  # noqa: E731

    # X > 0, symmetric.
    asym = float(np.max(np.abs(X - X.T))) if nx else 0.0
    if asym > tol["symmetry_rtol"] * max(float(np.max(np.abs(X))), 1e-300):
        failures.append(f"X is not symmetric (max |X - X^T| = {asym:.3e})")
    X = 0.5 * (X + X.T)
    eig_X = np.linalg.eigvalsh(X)
    min_eig_X, max_eig_X = float(eig_X[0]), float(eig_X[-1])
    if not min_eig_X > 0.0:
        failures.append(
            f"X is not positive definite (min eigenvalue {min_eig_X:.3e})"
        )
        # K = W X^-1 is meaningless; report what we have.
        return Certificate(
            passed=False,
            failures=failures,
            margins={"min_eig_X": min_eig_X, "max_eig_X": max_eig_X},
            norm=norm,
            gamma0=gamma0,
            actuators=act,
            tolerances=tol,
            notes=notes,
        )

    # Pruned actuators: their rows of W (and so of K) must be exactly zero.
    for i in pruned:
        if np.any(W[:, i, :]):
            failures.append(
                f"actuator {i} is pruned but its rows of W (so of K) are not "
                f"exactly zero (max |W| = {np.max(np.abs(W[:, i, :])):.3e})"
            )
    if gamma_ub is not None and act:
        worst = max(gammas[i] for i in act)
        if not norm_ok(worst, gamma_ub):
            failures.append(
                f"gamma_i = {worst:.6g} exceeds gamma_ub = {gamma_ub:.6g}"
            )
    for i in act:
        if not gammas[i] > 0:
            failures.append(
                f"actuator {i} is active but gamma_{i} = {gammas[i]:.3e} "
                "is not positive"
            )

    # The LMIs are affine in rho (so vertices suffice) unless a bilinear
    # product rho * rho appears: Bu(rho) W(rho) or Du(rho) W(rho).
    if W.shape[0] > 1 and (
        model.depends_on_parameter("Bu") or model.depends_on_parameter("Du")
    ):
        notes.append(
            "Bu or Du depends on rho and W is scheduled: the LMIs are "
            "quadratic in rho, so the vertex checks do not cover the box; "
            "the interior samples are checked as well"
        )
    if W.shape[0] == 1 and p > 0:
        notes.append("constant (robust, unscheduled) gain")

    vertices = model.vertices()
    samples = (
        model.sample(num_samples, seed=seed) if p > 0 and num_samples else
        np.zeros((0, p))
    )
    points = np.vstack([vertices, samples])
    num_vertices = vertices.shape[0]
    X_inv = np.linalg.inv(X)
    perf_family = "bounded_real" if norm == "hinf" else "h2_output"
    families = [perf_family, "gramian", "actuator"]
    lmi_v = dict.fromkeys(families, -math.inf)
    lmi_s = dict.fromkeys(families, -math.inf)
    lmi_rel = dict.fromkeys(families, -math.inf)
    lmi_act = [None] * nu
    first_lmi_failure = {}
    max_re = -math.inf
    perf_worst, perf_rho = -math.inf, None
    act_h2 = [0.0 if i in pruned else -math.inf for i in range(nu)]
    unstable_at = None
    perf_fail_at = None
    act_fail = {}

    def record(family, k, lam, scale, i=None):
        is_vertex = k < num_vertices
        bucket = lmi_v if is_vertex else lmi_s
        bucket[family] = max(bucket[family], lam)
        lmi_rel[family] = max(lmi_rel[family], lam / scale)
        if i is not None:
            lmi_act[i] = lam if lmi_act[i] is None else max(lmi_act[i], lam)
        if not lmi_ok(lam, scale):
            key = family if i is None else f"{family} {i}"
            first_lmi_failure.setdefault(key, (k, lam, scale))

    for k, rho in enumerate(points):
        m = model.evaluate(rho)
        Wr = _w_at(W, rho)
        # Theorem 1/2 in the paper's variables, He(M) = M + M^T.
        M = m.A @ X + m.Bu @ Wr
        He = M + M.T
        CX = m.Cz @ X + m.Du @ Wr
        if norm == "hinf":
            nw = m.Bw.shape[1]
            L = np.block([
                [He, m.Bw, CX.T],
                [m.Bw.T, -gamma0 * np.eye(nw), m.Dw.T],
                [CX, m.Dw, -gamma0 * np.eye(nz)],
            ])
        else:
            L = np.block([[-Z, CX], [CX.T, -X]])
        # Scales for the relative tolerance: the size of the terms that
        # cancel (the Gramian bound can be tight, with L itself near 0).
        lam, scale = _max_eig(L)
        record(perf_family, k, lam, max(scale, _norm2(He)))
        BBt = m.Bw @ m.Bw.T
        lam, _ = _max_eig(He + BBt)
        record("gramian", k, lam, _norm2(He) + _norm2(BBt))
        for i in act:
            Li = np.block([
                [np.array([[-gammas[i]]]), Wr[i:i + 1, :]],
                [Wr[i:i + 1, :].T, -X],
            ])
            record("actuator", k, *_max_eig(Li), i=i)

        # Closed loop at the frozen rho.
        K = Wr @ X_inv
        K[pruned, :] = 0.0  # exact zeros; nonzero W rows are failed above
        Acl, Bw, Ccl, Dw = m.closed_loop(K)
        re = float(np.max(np.linalg.eigvals(Acl).real)) if nx else -math.inf
        max_re = max(max_re, re)
        # A marginal mode can come out at -1e-17: ask for a decay rate
        # that rounding cannot produce.
        stable = re < -tol["stability_rtol"] * _norm2(Acl)
        if not stable and unstable_at is None:
            unstable_at = (k, re)
        if not stable:
            perf = math.inf  # both norms need internal stability
        elif norm == "hinf":
            perf = hinf_norm(Acl, Bw, Ccl, Dw, rtol=tol["hinf_rtol"])
        else:
            perf = h2_norm(Acl, Bw, Ccl, Dw)
        if perf > perf_worst:
            perf_worst, perf_rho = perf, rho
        if not norm_ok(perf, gamma0) and perf_fail_at is None:
            perf_fail_at = (k, perf)
        for i in act:
            v = h2_norm(Acl, Bw, K[i:i + 1, :]) if stable else math.inf
            act_h2[i] = max(act_h2[i], v)
            if not norm_ok(v, math.sqrt(max(gammas[i], 0.0))):
                act_fail.setdefault(i, (k, v))

    if norm == "h2":
        # tr(Z) < gamma0^2 (Theorem 2); Z is constant, so one check.
        tr = float(np.trace(Z)) - gamma0**2
        lmi_v["trace"] = tr
        lmi_rel["trace"] = tr / gamma0**2
        if not tr < tol["lmi_rtol"] * gamma0**2:
            first_lmi_failure["trace"] = (None, tr, gamma0**2)
        asym_z = float(np.max(np.abs(Z - Z.T)))
        if asym_z > tol["symmetry_rtol"] * max(np.max(np.abs(Z)), 1e-300):
            failures.append(
                f"Z is not symmetric (max |Z - Z^T| = {asym_z:.3e})"
            )

    def where(k):
        if k is None:
            return ""
        kind = "vertex" if k < num_vertices else "sample"
        return f" at {kind} rho = {np.round(points[k], 6).tolist()}"

    for key, (k, lam, scale) in first_lmi_failure.items():
        failures.append(
            f"LMI '{key}' violated{where(k)}: largest eigenvalue "
            f"{lam:.3e} > {tol['lmi_rtol']:.0e} * {scale:.3e}"
        )
    if unstable_at is not None:
        k, re = unstable_at
        failures.append(
            f"closed loop not Hurwitz{where(k)}: max real part {re:.3e} "
            f"(required < -{tol['stability_rtol']:.0e} ||Acl||)"
        )
    if perf_fail_at is not None:
        k, v = perf_fail_at
        label = "H-infinity" if norm == "hinf" else "H2"
        failures.append(
            f"closed-loop {label} norm of w -> z is {v:.6g} > gamma0 = "
            f"{gamma0:.6g}{where(k)}"
        )
    for i, (k, v) in sorted(act_fail.items()):
        failures.append(
            f"H2 norm of w -> u_{i} is {v:.6g} > sqrt(gamma_{i}) = "
            f"{math.sqrt(max(gammas[i], 0.0)):.6g}{where(k)}"
        )

    for bucket in (lmi_v, lmi_s, lmi_rel):
        if not act:
            bucket.pop("actuator", None)
    if samples.shape[0] == 0:
        lmi_s = {}
    margins = {
        "lmi_max_eigenvalue": lmi_v,
        "lmi_max_eigenvalue_samples": lmi_s,
        "lmi_relative_max_eigenvalue": lmi_rel,
        "lmi_actuator_max_eigenvalue": lmi_act,
        "min_eig_X": min_eig_X,
        "max_eig_X": max_eig_X,
        "max_closed_loop_real_part": max_re,
        "performance_norm": perf_worst,
        "performance_ratio": perf_worst / gamma0,
        "worst_performance_rho": (
            None if perf_rho is None else np.asarray(perf_rho).tolist()
        ),
        "actuator_h2_norm": act_h2,
        "actuator_h2_ratio": [
            (act_h2[i] / math.sqrt(gammas[i]) if gammas[i] > 0 else math.inf)
            if i in act else None
            for i in range(nu)
        ],
        "max_gamma_over_ub": (
            None if gamma_ub is None or not act
            else max(gammas[i] for i in act) / gamma_ub
        ),
        "num_vertices": int(num_vertices),
        "num_samples": int(samples.shape[0]),
        "num_points": int(points.shape[0]),
    }
    return Certificate(
        passed=not failures,
        failures=failures,
        margins=margins,
        norm=norm,
        gamma0=gamma0,
        actuators=act,
        tolerances=tol,
        notes=notes,
    )
