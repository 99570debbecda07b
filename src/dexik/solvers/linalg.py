"""Pseudo-inverses and null-space projectors for the CLIK resolution (paper §III, eqs. 10–13).

Notation: ``J`` is an ``m x n`` task Jacobian, ``J = U diag(s) V^T`` its thin singular value
decomposition (``s`` sorted decreasingly, ``k = min(m, n)`` values).

Rank decisions use a *relative* cutoff: singular values ``s_i <= rcond * s_max`` count as zero
(``s_max`` is the largest singular value of ``J``, or a reference scale given by the caller for a
projected Jacobian ``J N`` whose own largest singular value may be pure round-off). With
``r`` the numerical rank and ``V_r`` the first ``r`` right singular vectors:

- Moore–Penrose pseudo-inverse ``J^+ = V_r diag(1/s_1..1/s_r) U_r^T``;
- null-space projector (eq. 11) ``N = I - J^+ J = I - V_r V_r^T``: symmetric, idempotent,
  ``J N = 0``;
- right weighted pseudo-inverse ``J_W^+ = W^-1 J^T (J W^-1 J^T)^+`` (W symmetric positive
  definite): the minimum-``W``-norm solution ``min x^T W x`` s.t. ``J x = v`` (least squares when
  ``v`` is not reachable). With ``W = L L^T`` (Cholesky) and ``A = J L^-T``:
  ``J_W^+ = L^-T A^+``, which is how it is computed (no inverse of ``J W^-1 J^T`` is formed);
- damped least squares ``J_λ^+ = J^T (J J^T + λ² I)^-1 = (J^T J + λ² I)^-1 J^T``
  ``= V diag(s_i / (s_i² + λ²)) U^T``: the minimizer of ``||J x - v||² + λ² ||x||²``, bounded by
  ``||J_λ^+|| <= 1 / (2 λ)`` through singularities.

These functions are the building blocks of :mod:`dexik.solvers.nullspace`; the ``*_from_svd``
helpers let a caller that needs several of these quantities factor ``J`` once.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from dexik.exceptions import NumericalError, TaskError

__all__ = [
    "adaptive_damped_pinv",
    "adaptive_damping",
    "damped_pinv",
    "damped_pinv_from_svd",
    "nullspace_basis",
    "nullspace_projector",
    "numerical_rank",
    "pinv",
    "pinv_and_projector",
    "pinv_from_svd",
    "row_space_projector_from_svd",
    "strict_recursive",
    "thin_svd",
    "weighted_pinv",
]

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

DEFAULT_RCOND = 1e-10


# --------------------------------------------------------------------------------------------
# input checks
# --------------------------------------------------------------------------------------------


def _as_matrix(J: ArrayLike, label: str = "J") -> FloatArray:
    """``J`` as a finite 2-D float64 array (no copy when it already is one)."""
    arr = np.asarray(J, dtype=np.float64)
    if arr.ndim != 2:
        raise TaskError(f"{label} must be a 2-D matrix, got an array of shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise NumericalError(f"{label} has NaN or inf entries")
    return arr


def _check_rcond(rcond: float) -> None:
    if not (np.isfinite(rcond) and 0.0 <= rcond < 1.0):
        raise TaskError(f"rcond={rcond!r} must be finite and in [0, 1)")


# --------------------------------------------------------------------------------------------
# SVD building blocks
# --------------------------------------------------------------------------------------------


def thin_svd(J: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Thin SVD ``J = U diag(s) Vt`` (``U``: m x k, ``s``: k, ``Vt``: k x n, ``k = min(m, n)``).

    Empty matrices (``m = 0`` or ``n = 0``) give empty factors; a LAPACK failure is raised as
    :class:`NumericalError`.
    """
    m, n = J.shape
    if m == 0 or n == 0:
        return np.zeros((m, 0)), np.zeros(0), np.zeros((0, n))
    if m == 1:
        # one row a: J = [1] ||a|| (a / ||a||); no LAPACK call (frequent for scalar tasks)
        amax = float(np.abs(J).max())
        if amax > 0.0:  # scaled so that tiny or huge rows neither underflow nor overflow
            b = J / amax
            nb = float(np.sqrt(b[0] @ b[0]))
            return np.ones((1, 1)), np.array([amax * nb]), b / nb
        Vt = np.zeros((1, n))
        Vt[0, 0] = 1.0
        return np.ones((1, 1)), np.zeros(1), Vt
    try:
        U, s, Vt = np.linalg.svd(J, full_matrices=False)
    except np.linalg.LinAlgError as exc:
        raise NumericalError(f"SVD of a {m}x{n} matrix did not converge: {exc}") from exc
    return U, s, Vt


def numerical_rank(
    s: FloatArray, *, rcond: float = DEFAULT_RCOND, scale: float | None = None
) -> int:
    """Number of singular values ``s_i > rcond * scale`` (``scale`` defaults to ``s_max``).

    ``s`` must be sorted decreasingly (as returned by :func:`thin_svd`). A zero matrix has rank 0.
    """
    if s.size == 0:
        return 0
    ref = float(s[0]) if scale is None else float(scale)
    if ref <= 0.0:
        return 0
    cutoff = rcond * ref
    # s is sorted decreasingly: count the leading entries above the cutoff
    return int(np.count_nonzero(s > cutoff))


def pinv_from_svd(U: FloatArray, s: FloatArray, Vt: FloatArray, rank: int) -> FloatArray:
    """``V_r diag(1/s_r) U_r^T`` from a thin SVD truncated at ``rank``."""
    if rank == 0:
        return np.zeros((Vt.shape[1], U.shape[0]))
    return (Vt[:rank].T / s[:rank]) @ U[:, :rank].T


def damped_pinv_from_svd(
    U: FloatArray, s: FloatArray, Vt: FloatArray, damping: float, *, rank: int | None = None
) -> FloatArray:
    """``V diag(s_i / (s_i² + λ²)) U^T`` (``λ = damping``).

    With ``damping == 0`` this is the pseudo-inverse truncated at ``rank`` (required then).
    """
    if damping == 0.0:
        if rank is None:
            raise TaskError("damped_pinv_from_svd: damping 0 needs the numerical rank")
        return pinv_from_svd(U, s, Vt, rank)
    if s.size == 0:
        return np.zeros((Vt.shape[1], U.shape[0]))
    gains = s / (s * s + damping * damping)
    return (Vt.T * gains) @ U.T


def row_space_projector_from_svd(Vt: FloatArray, rank: int) -> FloatArray:
    """``J^+ J = V_r V_r^T``: orthogonal projector onto the row space of ``J``."""
    Vr = Vt[:rank]
    return Vr.T @ Vr


# --------------------------------------------------------------------------------------------
# pseudo-inverses
# --------------------------------------------------------------------------------------------


def pinv(J: ArrayLike, *, rcond: float = DEFAULT_RCOND) -> FloatArray:
    """Moore–Penrose pseudo-inverse ``J^+`` (n x m) by SVD with relative cutoff ``rcond``.

    Singular values ``s_i <= rcond * s_max`` are treated as zero, so ``J^+`` is the exact
    pseudo-inverse of the rank-``r`` truncation of ``J``. This is the right inverse of eq. (10)
    with identity weights: ``J^+ v`` is the minimum-norm least-squares solution of ``J x = v``.
    """
    A = _as_matrix(J)
    _check_rcond(rcond)
    U, s, Vt = thin_svd(A)
    return pinv_from_svd(U, s, Vt, numerical_rank(s, rcond=rcond))


def _cholesky_factor(W: ArrayLike, n: int) -> tuple[FloatArray, bool]:
    """Lower Cholesky factor of ``W`` (n x n SPD) or ``sqrt(w)`` for a diagonal given as 1-D.

    Returns ``(L, is_diagonal)``. Raises :class:`TaskError` if ``W`` is not symmetric positive
    definite or has the wrong shape.
    """
    Wa = np.asarray(W, dtype=np.float64)
    if not np.all(np.isfinite(Wa)):
        raise NumericalError("weight matrix W has NaN or inf entries")
    if Wa.ndim == 1:
        if Wa.shape != (n,):
            raise TaskError(f"weight vector W has shape {Wa.shape}, expected ({n},)")
        if np.any(Wa <= 0.0):
            raise TaskError(
                f"weight vector W must be positive (a diagonal SPD matrix), got min {Wa.min()}"
            )
        return np.sqrt(Wa), True
    if Wa.shape != (n, n):
        raise TaskError(f"weight matrix W has shape {Wa.shape}, expected ({n}, {n})")
    scale = float(np.max(np.abs(Wa))) if Wa.size else 0.0
    if not np.allclose(Wa, Wa.T, rtol=0.0, atol=1e-12 * max(scale, 1.0)):
        raise TaskError("weight matrix W must be symmetric positive definite; it is not symmetric")
    try:
        L = scipy.linalg.cholesky(Wa, lower=True, check_finite=False)
    except np.linalg.LinAlgError as exc:
        eig_min = float(np.linalg.eigvalsh(Wa)[0]) if n else 0.0
        raise TaskError(
            "weight matrix W must be symmetric positive definite; its smallest eigenvalue is "
            f"{eig_min:.3g}"
        ) from exc
    return L, False


def _to_metric(J: FloatArray, L: FloatArray, diagonal: bool) -> FloatArray:
    """``A = J L^-T`` (the Jacobian in the coordinates ``y = L^T x``)."""
    if diagonal:
        return J / L
    return scipy.linalg.solve_triangular(L, J.T, lower=True, check_finite=False).T


def _from_metric(Y: FloatArray, L: FloatArray, diagonal: bool) -> FloatArray:
    """``x = L^-T y`` for a vector or the rows of a matrix ``Y`` (n x ...)."""
    if diagonal:
        return Y / L if Y.ndim == 1 else Y / L[:, None]
    return scipy.linalg.solve_triangular(L, Y, lower=True, trans="T", check_finite=False)


def weighted_pinv(J: ArrayLike, W: ArrayLike, *, rcond: float = DEFAULT_RCOND) -> FloatArray:
    """Right weighted pseudo-inverse ``J_W^+ = W^-1 J^T (J W^-1 J^T)^+`` (eq. 10, weighted).

    ``W`` (n x n) must be symmetric positive definite; a 1-D array is taken as the diagonal of
    ``W``. ``J_W^+ v`` minimizes ``x^T W x`` among the least-squares solutions of ``J x = v``.
    It satisfies the Penrose conditions in the ``W`` metric: ``J X J = J``, ``X J X = X``,
    ``(J X)^T = J X`` and ``(W X J)^T = W X J``. Computed as ``L^-T (J L^-T)^+`` with
    ``W = L L^T``, the rank cutoff ``rcond`` applying to the singular values of ``J L^-T``.

    Raises :class:`TaskError` if ``W`` is not SPD or has the wrong shape.
    """
    A = _as_matrix(J)
    _check_rcond(rcond)
    L, diagonal = _cholesky_factor(W, A.shape[1])
    B = _to_metric(A, L, diagonal)
    U, s, Vt = thin_svd(B)
    return _from_metric(pinv_from_svd(U, s, Vt, numerical_rank(s, rcond=rcond)), L, diagonal)


def _check_damping(damping: float, label: str = "damping") -> float:
    lam = float(damping)
    if not (np.isfinite(lam) and lam >= 0.0):
        raise TaskError(f"{label}={damping!r} must be finite and >= 0")
    return lam


def damped_pinv(J: ArrayLike, *, damping: float) -> FloatArray:
    """Damped least-squares inverse ``J^T (J J^T + λ² I)^-1`` with fixed ``λ = damping``.

    Equal to ``(J^T J + λ² I)^-1 J^T``; the smaller of the two SPD systems is factored by
    Cholesky (no explicit inverse). ``J_λ^+ v`` minimizes ``||J x - v||² + λ² ||x||²``; its norm is
    at most ``||v|| / (2 λ)`` whatever the rank of ``J``. ``damping = 0`` gives :func:`pinv`.
    """
    A = _as_matrix(J)
    lam = _check_damping(damping)
    if lam == 0.0:
        return pinv(A)
    m, n = A.shape
    if m == 0 or n == 0:
        return np.zeros((n, m))
    lam2 = lam * lam
    try:
        if m <= n:
            M = A @ A.T
            M.flat[:: m + 1] += lam2
            cf = scipy.linalg.cho_factor(M, lower=True, check_finite=False)
            # (J J^T + λ²I)^-1 J is (m x n); its transpose is J^T (J J^T + λ²I)^-1
            return np.ascontiguousarray(scipy.linalg.cho_solve(cf, A, check_finite=False).T)
        M = A.T @ A
        M.flat[:: n + 1] += lam2
        cf = scipy.linalg.cho_factor(M, lower=True, check_finite=False)
        return scipy.linalg.cho_solve(cf, A.T, check_finite=False)
    except np.linalg.LinAlgError:
        # λ² below round-off of ||J||²: the damped system is numerically singular; use the SVD
        logger.debug("damped_pinv: Cholesky failed (damping %g), using the SVD form", lam)
        U, s, Vt = thin_svd(A)
        return damped_pinv_from_svd(U, s, Vt, lam, rank=numerical_rank(s))


def adaptive_damping(sigma_min: float, *, epsilon: float, lambda_max: float) -> float:
    """Damping factor of the singular-value-adaptive law (returns ``λ``, not ``λ²``).

    ``λ² = (1 - (σ_min / ε)²) λ_max²`` if ``σ_min < ε``, else ``λ² = 0``.

    This is the damped least-squares (singularity-robust) inverse of Nakamura & Hanafusa (1986)
    with a damping that is switched on only near a singularity, measured by the smallest singular
    value as in Maciejewski & Klein (1988); the quadratic law itself is the form reviewed by
    Chiaverini, Siciliano & Egeland (1994). ``λ`` is continuous in ``σ_min`` (zero at ``σ_min = ε``,
    ``λ_max`` at ``σ_min = 0``), so the inverse is continuous through the threshold.
    """
    eps = float(epsilon)
    lmax = _check_damping(lambda_max, "lambda_max")
    if not (np.isfinite(eps) and eps > 0.0):
        raise TaskError(f"epsilon={epsilon!r} must be finite and > 0")
    if sigma_min >= eps:
        return 0.0
    ratio = sigma_min / eps
    return lmax * float(np.sqrt(max(0.0, 1.0 - ratio * ratio)))


def adaptive_damped_pinv(
    J: ArrayLike, *, epsilon: float, lambda_max: float, rcond: float = DEFAULT_RCOND
) -> FloatArray:
    """Damped least-squares inverse with the singular-value-adaptive damping of
    :func:`adaptive_damping`: ``V diag(s_i / (s_i² + λ²)) U^T``.

    ``σ_min`` is the smallest of the ``min(m, n)`` singular values of ``J`` (zero for a
    rank-deficient ``J``). Far from singularities (``σ_min >= ε``) this is exactly :func:`pinv`
    (with cutoff ``rcond``); near them the damping grows continuously to ``λ_max``.
    """
    A = _as_matrix(J)
    _check_rcond(rcond)
    U, s, Vt = thin_svd(A)
    sigma_min = float(s[-1]) if s.size else 0.0
    lam = adaptive_damping(sigma_min, epsilon=epsilon, lambda_max=lambda_max)
    return damped_pinv_from_svd(U, s, Vt, lam, rank=numerical_rank(s, rcond=rcond))


# --------------------------------------------------------------------------------------------
# null spaces
# --------------------------------------------------------------------------------------------


def nullspace_projector(
    J: ArrayLike, J_pinv: ArrayLike | None = None, *, rcond: float = DEFAULT_RCOND
) -> FloatArray:
    """Projector onto the null space of ``J``, ``N = I - J^+ J`` (eq. 11).

    Without ``J_pinv`` it is computed from the SVD as ``I - V_r V_r^T`` (exactly symmetric, rank
    cutoff ``rcond``). With ``J_pinv`` given, ``I - J_pinv J`` is returned as is: it is an
    orthogonal projector only if ``J_pinv`` is the Moore–Penrose inverse (a weighted inverse gives
    the ``W``-orthogonal projector, a damped one no projector at all).
    """
    A = _as_matrix(J)
    n = A.shape[1]
    if J_pinv is not None:
        X = _as_matrix(J_pinv, "J_pinv")
        if X.shape != (n, A.shape[0]):
            raise TaskError(f"J_pinv has shape {X.shape}, expected {(n, A.shape[0])}")
        N = -(X @ A)
        N.flat[:: n + 1] += 1.0
        return N
    _check_rcond(rcond)
    _, s, Vt = thin_svd(A)
    N = -row_space_projector_from_svd(Vt, numerical_rank(s, rcond=rcond))
    N.flat[:: n + 1] += 1.0
    return N


def pinv_and_projector(
    J: ArrayLike, *, rcond: float = DEFAULT_RCOND
) -> tuple[FloatArray, FloatArray]:
    """``(J^+, I - J^+ J)`` from a single SVD (same cutoff for both)."""
    A = _as_matrix(J)
    _check_rcond(rcond)
    U, s, Vt = thin_svd(A)
    r = numerical_rank(s, rcond=rcond)
    n = A.shape[1]
    N = -row_space_projector_from_svd(Vt, r)
    N.flat[:: n + 1] += 1.0
    return pinv_from_svd(U, s, Vt, r), N


def nullspace_basis(J: ArrayLike, rcond: float = DEFAULT_RCOND) -> FloatArray:
    """Orthonormal basis ``Z`` (n x (n - r)) of the null space of ``J``: ``J Z = 0``,
    ``Z^T Z = I`` and ``Z Z^T = I - J^+ J``."""
    A = _as_matrix(J)
    _check_rcond(rcond)
    m, n = A.shape
    if m == 0 or n == 0:
        return np.eye(n)
    try:
        _, s, Vt = np.linalg.svd(A, full_matrices=True)
    except np.linalg.LinAlgError as exc:
        raise NumericalError(f"SVD of a {m}x{n} matrix did not converge: {exc}") from exc
    r = numerical_rank(s, rcond=rcond)
    return np.ascontiguousarray(Vt[r:].T)


# --------------------------------------------------------------------------------------------
# reference hierarchy
# --------------------------------------------------------------------------------------------


def strict_recursive(
    levels: Sequence[tuple[ArrayLike, ArrayLike]], *, rcond: float = DEFAULT_RCOND
) -> FloatArray:
    """Strict task-priority solution of an equality stack (Siciliano & Slotine, 1991).

    ``levels`` is ``[(J_1, v_1), (J_2, v_2), ...]`` in decreasing priority. With ``xdot_0 = 0``
    and ``N_0 = I``::

        xdot_k = xdot_{k-1} + (J_k N_{k-1})^+ (v_k - J_k xdot_{k-1})
        N_k    = I - [J_1; ...; J_k]^+ [J_1; ...; J_k]  =  N_{k-1} - (J_k N_{k-1})^+ (J_k N_{k-1})

    The result is the minimum-norm solution of the lexicographic least-squares problem: each level
    is met as well as possible without changing the residual of any level above it. The rank of
    ``J_k N_{k-1}`` (k > 1) is cut at ``rcond * ||J_k||_F`` (relative to the unprojected
    Jacobian, so that a task fully dependent on higher ones contributes nothing).
    """
    if not levels:
        raise TaskError("strict_recursive: no levels given")
    _check_rcond(rcond)
    Js = [_as_matrix(J, f"J_{k + 1}") for k, (J, _) in enumerate(levels)]
    n = Js[0].shape[1]
    xdot = np.zeros(n)
    N = np.eye(n)
    for k, (J, (_, v_in)) in enumerate(zip(Js, levels, strict=True)):
        v = np.asarray(v_in, dtype=np.float64)
        if J.shape[1] != n or v.shape != (J.shape[0],):
            raise TaskError(
                f"level {k + 1}: J {J.shape} and v {v.shape} do not match n={n} variables"
            )
        JN = J @ N
        U, s, Vt = thin_svd(JN)
        # level 1 is cut like pinv(J_1); projected Jacobians relative to ||J_k||_F
        r = numerical_rank(s, rcond=rcond, scale=None if k == 0 else float(np.linalg.norm(J)))
        xdot = xdot + pinv_from_svd(U, s, Vt, r) @ (v - J @ xdot)
        N = N - row_space_projector_from_svd(Vt, r)
    return xdot
