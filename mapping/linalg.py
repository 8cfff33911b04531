"""Rank-revealing linear algebra shared by the grasp maps: one SVD, many subspaces.

Every rank decision is relative: a singular value counts when σ_i > rtol · σ_max. The
kernels (numba, compiled once and cached) serve both the Python helpers below and the
compiled slave mapping cycle, so there is one implementation of each.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from mapping.jit import njit

#: Default relative tolerance for rank decisions (σ_i > rtol · σ_max).
DEFAULT_RTOL = 1e-9


#: Up to this many entries :func:`require_finite` checks in Python rather than numpy.
_SMALL = 16


def require_finite(name: str, a: np.ndarray) -> np.ndarray:
    """Return ``a`` as a float array, or raise ValueError naming it when it holds NaN/inf."""
    arr = np.asarray(a, dtype=float)
    if arr.size <= _SMALL:  # hot paths check 3- to 6-vectors: a Python loop is 3x faster
        finite = all(map(math.isfinite, arr.ravel().tolist()))
    else:
        finite = bool(np.isfinite(arr).all())
    if not finite:
        raise ValueError(f"{name} contains NaN or inf")
    return arr


@njit(cache=True)
def numerical_rank(s: np.ndarray, rtol: float = DEFAULT_RTOL) -> int:
    """Number of singular values above rtol · σ_max (s sorted descending)."""
    rank = s.size
    if rank == 0 or s[0] <= 0.0:
        return 0
    threshold = rtol * s[0]
    while rank and s[rank - 1] <= threshold:  # sorted descending: drop the small tail
        rank -= 1
    return rank


@njit(cache=True)
def svd_kernel(a: np.ndarray, rtol: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Full SVD A = U diag(s) Vt (LAPACK dgesdd) and the numerical rank of A (size > 0)."""
    U, s, Vt = np.linalg.svd(a, full_matrices=True)
    return U, s, Vt, numerical_rank(s, rtol)


class Svd(NamedTuple):
    """Full SVD A = U diag(s) Vt with its numerical rank; the subspaces come from it."""

    U: np.ndarray  # (m, m)
    s: np.ndarray  # (min(m, n),) descending
    Vt: np.ndarray  # (n, n)
    rank: int

    def range(self) -> np.ndarray:
        """Orthonormal basis (columns) of R(A)."""
        return self.U[:, : self.rank]

    def left_null(self) -> np.ndarray:
        """Orthonormal basis (columns) of N(Aᵀ)."""
        return self.U[:, self.rank :]

    def null(self) -> np.ndarray:
        """Orthonormal basis (columns) of N(A)."""
        return self.Vt[self.rank :].T

    def pinv(self) -> np.ndarray:
        """Moore-Penrose pseudo-inverse A⁺ restricted to the numerical rank."""
        r = self.rank
        return (self.Vt[:r].T / self.s[:r]) @ self.U[:, :r].T


def svd(a: np.ndarray, rtol: float = DEFAULT_RTOL, check_finite: bool = True) -> Svd:
    """Full SVD with numerical rank (:func:`svd_kernel`); ValueError on NaN/inf input.

    ``check_finite=False`` skips the NaN/inf check for input the caller has already checked.
    """
    arr = require_finite("matrix", a) if check_finite else np.asarray(a, dtype=float)
    if arr.ndim != 2:
        raise ValueError(f"svd needs a matrix, got shape {arr.shape}")
    if arr.size == 0:
        return Svd(np.eye(arr.shape[0]), np.zeros(0), np.eye(arr.shape[1]), 0)
    return Svd(*svd_kernel(np.ascontiguousarray(arr), float(rtol)))


@njit(cache=True)
def _upper_triangular_inverse(R: np.ndarray) -> np.ndarray:
    """R⁻¹ of an upper triangular R with a non-zero diagonal, by back substitution.

    numba's np.linalg has no triangular solver (LAPACK dtrtri); np.linalg.inv (an LU of a
    matrix that is already triangular) measured ~1 µs slower per call on the 6–15-row factors
    of the slave cycle, where the budget is a few µs.
    """
    m = R.shape[0]
    W = np.zeros((m, m))
    for c in range(m):
        W[c, c] = 1.0 / R[c, c]
        for i in range(c - 1, -1, -1):
            x = 0.0
            for k in range(i + 1, c + 1):
                x -= R[i, k] * W[k, c]
            W[i, c] = x / R[i, i]
    return W


@njit(cache=True)
def spd_inverse_kernel(a: np.ndarray) -> tuple[np.ndarray, bool]:
    """A⁻¹ = L⁻ᵀ L⁻¹ from the Cholesky factor A = L Lᵀ (np.linalg.cholesky, LAPACK dpotrf,
    lower triangle of A used), L⁻ᵀ by :func:`_upper_triangular_inverse`, the product by BLAS.

    Returns (A⁻¹, True), or (zeros, False) when A is not positive definite.
    """
    try:
        L = np.linalg.cholesky(a)
    except Exception:  # LinAlgError: a pivot ≤ 0
        return np.zeros(a.shape), False
    for j in range(a.shape[0]):
        if not L[j, j] > 0.0:  # a NaN in A reaches the diagonal; dpotrf lets it through
            return np.zeros(a.shape), False
    W = _upper_triangular_inverse(L.T)  # L⁻ᵀ
    return W @ W.T, True


def spd_inverse(a: np.ndarray, name: str = "matrix", check_finite: bool = True) -> np.ndarray:
    """Inverse of a symmetric positive definite matrix (Cholesky, :func:`spd_inverse_kernel`).

    Raises ValueError naming ``name`` when it is not positive definite.
    """
    arr = require_finite(name, a) if check_finite else np.asarray(a, dtype=float)
    n = arr.shape[0]
    if arr.shape != (n, n):
        raise ValueError(f"{name} must be square, got shape {arr.shape}")
    inv, ok = spd_inverse_kernel(np.ascontiguousarray(arr))
    if not ok:
        raise ValueError(f"{name} is not symmetric positive definite")
    return inv


#: The SVD-free factorisations below are used up to this bound on the condition number.
FAST_CONDITION_MAX = 1e6


@njit(cache=True)
def certified_inverse_kernel(
    a: np.ndarray, sigma_floor: float, rtol: float
) -> tuple[np.ndarray, bool]:
    """A⁻¹ of a square A (np.linalg.inv: LAPACK dgetrf/dgetri, LU with partial pivoting) when
    its singular values are certified to pass σ_min ≥ sigma_floor and σ_min > rtol σ_max, with
    σ_min ≥ 1/‖A⁻¹‖_F and σ_max ≤ ‖A‖_F, and ‖A‖_F ‖A⁻¹‖_F ≤ FAST_CONDITION_MAX;
    (identity, False) else.

    Then A⁻¹ is the (undamped, full-rank) pseudo-inverse an SVD would give, to rounding.
    """
    try:
        inv = np.linalg.inv(a.T).T  # = A⁻¹, in C order
    except Exception:  # LinAlgError: exactly singular, or not finite
        return np.eye(a.shape[0]), False
    norm, norm_inv = np.linalg.norm(a), np.linalg.norm(inv)
    sigma_min = 1.0 / norm_inv
    ok = (sigma_min >= sigma_floor and sigma_min > rtol * norm
          and norm * norm_inv <= FAST_CONDITION_MAX)
    return inv, ok


@njit(cache=True)
def certified_null_space_kernel(a: np.ndarray, rtol: float) -> tuple[np.ndarray, bool]:
    """Qᵀ (m, n) of the QR factorisation Aᵀ = Q R (np.linalg.qr: LAPACK dgeqrf/dorgqr) of a
    wide A (m < n) certified to have full row rank (σ_min > rtol σ_max, with
    σ_min ≥ 1/‖R⁻¹‖_F and σ_max ≤ ‖A‖_F, condition bound ≤ FAST_CONDITION_MAX, R⁻¹ from
    :func:`_upper_triangular_inverse`); (partial, False) else.

    The rows of Qᵀ are an orthonormal basis of R(Aᵀ), like Vt[:m] of an SVD, so
    x − Q Qᵀ x is the projection of x onto N(A) = R(Aᵀ)^⊥.
    """
    m, n = a.shape
    if m >= n:
        return np.eye(n)[:m], False
    try:
        Q, R = np.linalg.qr(a.T)
    except Exception:  # LinAlgError: not finite
        return np.eye(n)[:m], False
    Qt = np.ascontiguousarray(Q.T)
    for k in range(m):
        if R[k, k] == 0.0:
            return Qt, False
    norm, norm_inv = np.linalg.norm(a), np.linalg.norm(_upper_triangular_inverse(R))
    ok = 1.0 / norm_inv > rtol * norm and norm * norm_inv <= FAST_CONDITION_MAX
    return Qt, ok


def null_space(a: np.ndarray, rtol: float = DEFAULT_RTOL) -> np.ndarray:
    """Orthonormal basis (columns) of N(A)."""
    return svd(a, rtol).null()


def range_space(a: np.ndarray, rtol: float = DEFAULT_RTOL) -> np.ndarray:
    """Orthonormal basis (columns) of R(A)."""
    return svd(a, rtol).range()


def pinv(a: np.ndarray, rtol: float = DEFAULT_RTOL) -> np.ndarray:
    """Moore-Penrose pseudo-inverse with a relative rank tolerance."""
    return svd(a, rtol).pinv()


@njit(cache=True)
def mu_squared_kernel(sigma_min: float, sigma_threshold: float, mu_max: float) -> float:
    """μ² = 0 while σ_min ≥ sigma_threshold, else (1 − (σ_min / sigma_threshold)²) μ_max²."""
    if sigma_min >= sigma_threshold:
        return 0.0
    return (1.0 - (sigma_min / sigma_threshold) ** 2) * mu_max**2


class Damping(NamedTuple):
    """Variable damping for least squares near singularities (Nakamura & Hanafusa 1986).

    μ² = 0 while σ_min ≥ sigma_threshold, else μ² = (1 − (σ_min / sigma_threshold)²) mu_max².
    Units are those of the matrix' singular values (m/rad for a contact Jacobian in SI; the
    defaults suit fingers with centimetre links).
    """

    sigma_threshold: float = 5e-3
    mu_max: float = 1e-2

    def mu_squared(self, sigma_min: float) -> float:
        """Damping μ² for a matrix whose smallest singular value is σ_min."""
        return mu_squared_kernel(float(sigma_min), float(self.sigma_threshold),
                                 float(self.mu_max))


@njit(cache=True)
def damped_pinv_kernel(
    U: np.ndarray, s: np.ndarray, Vt: np.ndarray, sigma_threshold: float, mu_max: float
) -> np.ndarray:
    """A# = V diag(σ / (σ² + μ²)) Uᵀ, μ² from :func:`mu_squared_kernel`.

    With μ = 0 singular values below 1e-15 · σ_max are dropped (plain pseudo-inverse).
    """
    k = s.size
    if k == 0:
        return np.zeros((Vt.shape[0], U.shape[0]))
    mu2 = mu_squared_kernel(s[k - 1], sigma_threshold, mu_max)
    gain = np.zeros(k)
    for i in range(k):
        if mu2 > 0.0:
            gain[i] = s[i] / (s[i] * s[i] + mu2)
        elif s[i] > 1e-15 * s[0]:
            gain[i] = 1.0 / s[i]
    return (Vt[:k].T * gain) @ np.ascontiguousarray(U[:, :k].T)
