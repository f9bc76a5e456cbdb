"""Closed-loop system norms from state-space matrices (numpy and scipy).

:func:`hinf_norm` (Hamiltonian bisection with attained lower bounds) and
:func:`h2_norm` (controllability Gramian) are what
:func:`drake_sparse.certify.certify.certify_design` checks a design's frozen-rho
closed loops with; they never call an LMI solver.
"""

import math

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from drake_sparse.common.errors import InvalidArgumentError

__all__ = ["h2_norm", "hinf_norm"]


def _state_space(
    A: ArrayLike, B: ArrayLike, C: ArrayLike, D: ArrayLike | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Validates (A, B, C, D) and returns float arrays (D zero if None)."""
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    C = np.asarray(C, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise InvalidArgumentError(
            f"A must be a square matrix, got shape {A.shape}"
        )
    n = A.shape[0]
    if B.ndim != 2 or B.shape[0] != n:
        raise InvalidArgumentError(
            f"B must have shape ({n}, m) to match A, got {B.shape}"
        )
    if C.ndim != 2 or C.shape[1] != n:
        raise InvalidArgumentError(
            f"C must have shape (p, {n}) to match A, got {C.shape}"
        )
    if D is None:
        D = np.zeros((C.shape[0], B.shape[1]))
    D = np.asarray(D, dtype=float)
    if D.shape != (C.shape[0], B.shape[1]):
        raise InvalidArgumentError(
            f"D must have shape {(C.shape[0], B.shape[1])} to match C and "
            f"B, got {D.shape}"
        )
    for name, M in (("A", A), ("B", B), ("C", C), ("D", D)):
        if not np.all(np.isfinite(M)):
            raise InvalidArgumentError(f"{name} has non-finite entries")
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


def hinf_norm(A: ArrayLike, B: ArrayLike, C: ArrayLike,
              D: ArrayLike | None = None, *, rtol: float = 1e-6) -> float:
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
        raise InvalidArgumentError(f"rtol must be in (0, 1), got {rtol}")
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


def h2_norm(A: ArrayLike, B: ArrayLike, C: ArrayLike,
            D: ArrayLike | None = None) -> float:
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
