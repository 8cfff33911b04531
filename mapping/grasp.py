"""Grasp matrix, stiffness and the quasi-static grasp maps (telemanipulation §II).

Sign convention (used everywhere in this project): **w = G λ**, where λ stacks the forces the
fingers apply to the object at the contacts, [f1x f1y f1z f2x …], and w = [f; m] is the net
force and moment they exert about ``object_center``. Telemanipulation eq. 1 writes w = −G λ
because its w is the external load the contacts balance; the matrix G is the same. The
kinematic dual is Δp_o = Gᵀ Δu with Δu = [Δo; Δφ] (telemanipulation eq. 2).

Planar grasps have contact points of dimension 2 (G is 3 × 2nc, w = [fx fy mz]); spatial
grasps have dimension 3 (G is 6 × 3nc). The dimension is inferred from ``contact_points``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from mapping.jit import njit
from mapping.linalg import (
    DEFAULT_RTOL,
    null_space,
    pinv,
    range_space,
    require_finite,
    spd_inverse,
    svd,
)


@njit(cache=True)
def grasp_matrix_kernel(p: np.ndarray, o: np.ndarray) -> np.ndarray:
    """G = [G_1 … G_nc], G_i = [I; [r_i ×]], r_i = p_i − o; planar G_i = [I₂; (−r_iy, r_ix)].

    [r×] = [[0, −rz, ry], [rz, 0, −rx], [−ry, rx, 0]] (hybrid-closure eq. 1).
    """
    nc, d = p.shape
    G = np.zeros((d * (d + 1) // 2, d * nc))
    for i in range(nc):
        c = d * i
        for k in range(d):
            G[k, c + k] = 1.0
        if d == 3:
            rx, ry, rz = p[i, 0] - o[0], p[i, 1] - o[1], p[i, 2] - o[2]
            G[3, c + 1], G[3, c + 2] = -rz, ry
            G[4, c], G[4, c + 2] = rz, -rx
            G[5, c], G[5, c + 1] = -ry, rx
        else:
            G[2, c], G[2, c + 1] = -(p[i, 1] - o[1]), p[i, 0] - o[0]
    return G


def _contact_points(contact_points: np.ndarray, object_center: np.ndarray, check_finite: bool):
    if check_finite:
        p = require_finite("contact_points", contact_points)
        o = require_finite("object_center", object_center)
    else:
        p = np.asarray(contact_points, dtype=float)
        o = np.asarray(object_center, dtype=float)
    if p.ndim != 2 or p.shape[0] < 1 or p.shape[1] not in (2, 3):
        raise ValueError(f"contact_points must have shape (nc, 2) or (nc, 3), got {p.shape}")
    if o.shape != (p.shape[1],):
        raise ValueError(f"object_center must have shape ({p.shape[1]},), got {o.shape}")
    return p, o


def grasp_matrix(
    contact_points: np.ndarray, object_center: np.ndarray, check_finite: bool = True
) -> np.ndarray:
    """Hard-finger grasp matrix G with w = G λ (telemanipulation eq. 1, opposite sign).

    G = [G_1 … G_nc], G_i = [I; [r_i ×]], r_i = p_i − o (hybrid-closure eq. 1). Planar:
    G_i = [I₂; (−r_iy, r_ix)]. ``check_finite=False`` skips the NaN/inf check (hot paths whose
    caller has checked).
    """
    p, o = _contact_points(contact_points, object_center, check_finite)
    return grasp_matrix_kernel(np.ascontiguousarray(p), np.ascontiguousarray(o))


def stack_jacobians(
    contact_jacobians: Sequence[np.ndarray], columns: Sequence[int] | None = None, d: int = 3
) -> np.ndarray:
    """Hand Jacobian J (d·nc × nq) with Δp_h = J Δq (telemanipulation eq. 4).

    Each entry is one contact's Jacobian over all joints; only its first ``d`` (linear) rows
    are used, so a 6 × nv Pinocchio frame Jacobian (LOCAL_WORLD_ALIGNED) can be passed as is.
    ``columns`` selects the actuated joints.
    """
    if len(contact_jacobians) == 0:
        raise ValueError("stack_jacobians needs at least one contact Jacobian")
    blocks = [np.asarray(b, dtype=float) for b in contact_jacobians]
    if any(b.ndim != 2 or b.shape[0] < d for b in blocks):
        raise ValueError(f"every contact Jacobian needs at least {d} rows")
    J = np.concatenate([b[:d] for b in blocks])  # blocks are 2-D (checked): a row stack
    if not np.isfinite(J).all():
        bad = next(i for i, b in enumerate(blocks) if not np.isfinite(b[:d]).all())
        raise ValueError(f"contact_jacobians[{bad}] contains NaN or inf")
    return J if columns is None else J[:, list(columns)]


def _compliance(k: np.ndarray | float, n: int, name: str) -> np.ndarray:
    """(n, n) inverse of a stiffness given as an SPD matrix, a positive diagonal or a scalar."""
    if isinstance(k, float | int):  # the common case, without numpy's per-call overhead
        if not math.isfinite(k):
            raise ValueError(f"{name} contains NaN or inf")
        if k <= 0.0:
            raise ValueError(f"{name} must be positive, got {float(k)}")
        return np.eye(n) / k
    a = require_finite(name, k)
    if a.ndim == 0:
        if a <= 0.0:
            raise ValueError(f"{name} must be positive, got {float(a)}")
        return np.eye(n) / a
    if a.ndim == 1:
        if a.shape != (n,) or (a <= 0.0).any():
            raise ValueError(f"{name} as a diagonal must hold {n} positive stiffnesses")
        return np.diag(1.0 / a)
    if a.shape != (n, n):
        raise ValueError(f"{name} must be ({n}, {n}), a length-{n} diagonal or a scalar")
    return spd_inverse(a, name)


@njit(cache=True)
def compliance_kernel(J: np.ndarray, Cc: np.ndarray, Cq: np.ndarray) -> np.ndarray:
    """C = Cc + J Cq Jᵀ with the contact and joint compliances Cc = Kc⁻¹, Cq = Kq⁻¹ (BLAS)."""
    C = J @ Cq @ J.T
    C += Cc
    return C


def contact_compliance(J: np.ndarray, Kc: np.ndarray | float, Kq: np.ndarray | float) -> np.ndarray:
    """C = Kc⁻¹ + J Kq⁻¹ Jᵀ = K⁻¹, the compliance seen at the contacts (telemanipulation §II).

    Kc (contact) and Kq (joint) may be SPD matrices, positive diagonals or scalars.
    """
    J = require_finite("J", J)
    if J.ndim != 2:
        raise ValueError(f"J must be a matrix, got shape {J.shape}")
    nl, nq = J.shape
    return compliance_kernel(np.ascontiguousarray(J), _compliance(Kc, nl, "Kc"),
                             _compliance(Kq, nq, "Kq"))


def equivalent_stiffness(
    J: np.ndarray, Kc: np.ndarray | float, Kq: np.ndarray | float
) -> np.ndarray:
    """K = (Kc⁻¹ + J Kq⁻¹ Jᵀ)⁻¹ (telemanipulation §II, misprint fixed: Kq⁻¹, not Kq)."""
    return spd_inverse(contact_compliance(J, Kc, Kq), "Kc⁻¹ + J Kq⁻¹ Jᵀ")


class QuasistaticMaps(NamedTuple):
    """Linearised response to a joint-reference change Δq_ref (telemanipulation eqs. 6–7)."""

    V: np.ndarray  # (D, nq): Δu = V Δq_ref
    P: np.ndarray  # (nl, nq): Δλ = P Δq_ref


def quasistatic_maps(
    G: np.ndarray, J: np.ndarray, K: np.ndarray, rtol: float = DEFAULT_RTOL
) -> QuasistaticMaps:
    """V = (G K Gᵀ)⁻¹ G K J (eq. 6), P = (I − K Gᵀ (G K Gᵀ)⁻¹ G) K J (eq. 7).

    When G is rank deficient (two contacts, collinear contacts: N(Gᵀ) ≠ 0, the object is free
    to turn about the contact line) the inverse becomes the pseudo-inverse: V gives the
    minimum-norm object motion, with no component in N(Gᵀ), and G P = 0 still holds.
    """
    G, J, K = (require_finite(n, a) for n, a in (("G", G), ("J", J), ("K", K)))
    if J.shape[0] != G.shape[1] or K.shape != (J.shape[0], J.shape[0]):
        raise ValueError(f"shapes do not match: G {G.shape}, J {J.shape}, K {K.shape}")
    KJ = K @ J
    V = pinv(G @ K @ G.T, rtol) @ (G @ KJ)
    return QuasistaticMaps(V=V, P=KJ - K @ G.T @ V)


def controllable_internal_forces(
    G: np.ndarray, J: np.ndarray, K: np.ndarray, rtol: float = DEFAULT_RTOL
) -> np.ndarray:
    """E: orthonormal basis (columns) of R(P) = R((I − G_K# G) K J) (telemanipulation §II)."""
    return range_space(quasistatic_maps(G, J, K).P, rtol)


class RigidBodyMotions(NamedTuple):
    """Γ = N([J, −Gᵀ]) split into joint rows Γ_qc and object rows Γ_uc (telemanipulation eq. 8)."""

    Gamma_qc: np.ndarray  # (nq, a)
    Gamma_uc: np.ndarray  # (D, a)


def rigid_body_motions(
    G: np.ndarray, J: np.ndarray, rtol: float = DEFAULT_RTOL
) -> RigidBodyMotions:
    """Orthonormal basis of N([J, −Gᵀ]) (telemanipulation eq. 8), rows split [Γ_qc; Γ_uc]."""
    G, J = require_finite("G", G), require_finite("J", J)
    if J.shape[0] != G.shape[1]:
        raise ValueError(f"J has {J.shape[0]} rows but G has {G.shape[1]} columns")
    Gamma = null_space(np.hstack([J, -G.T]), rtol)
    nq = J.shape[1]
    return RigidBodyMotions(Gamma_qc=Gamma[:nq], Gamma_uc=Gamma[nq:])


def min_singular_value(G: np.ndarray) -> float:
    """σ_min(G): distance of the grasp from losing force closure in its worst direction."""
    s = np.linalg.svd(require_finite("G", G), compute_uv=False)
    return float(s[-1])


def isotropy_index(G: np.ndarray) -> float:
    """σ_min(G) / σ_max(G) ∈ [0, 1]; 1 is a perfectly isotropic grasp."""
    s = np.linalg.svd(require_finite("G", G), compute_uv=False)
    return float(s[-1] / s[0]) if s[0] > 0 else 0.0


def manipulability_ellipsoid_volume(G: np.ndarray, J: np.ndarray) -> float:
    """√det(H Hᵀ), H = (G Gᵀ)⁻¹ G J: volume (up to a constant) of the object-velocity ellipsoid.

    0 when G is not of full row rank (the object is not fully restrained) or H is rank deficient.
    """
    G, J = require_finite("G", G), require_finite("J", J)
    sG = svd(G)
    if sG.rank < G.shape[0]:
        return 0.0
    H = np.linalg.solve(G @ G.T, G @ J)
    if H.shape[1] < H.shape[0]:
        return 0.0
    return float(np.prod(np.linalg.svd(H, compute_uv=False)))
