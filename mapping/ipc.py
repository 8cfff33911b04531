"""Intrinsically Passive Controller (IPC): stiffness and damping design (IPC paper §III).

The IPC ties a virtual object x_v to its desired pose by the object spring K_o ("hand
configuration spring") and to each fingertip by an isotropic coupling spring of K_c; the
virtual contact points (the springs' far ends, fixed in the virtual object) form the virtual
grasp map G_v, the real contact points the real grasp map G_r (IPC paper eqs. 7–15).

Conventions of this project (mapping/grasp.py): w = G f (f the stacked forces on the object),
δp = Gᵀ δx (x = [o; φ] the object twist); G is 6 × 3N, K_c 3N × 3N, K_o and K_eff 6 × 6
([N/m, N·m/rad] blocks). With p_c = G_vᵀ x_v, p_f = G_rᵀ x_r the springs' energy is
½ x_vᵀ K_o x_v + ½ (p_c − p_f)ᵀ K_c (p_c − p_f), whose Hessian in (x_v, x_r) is IPC paper
eq. 18: G_E K̄ G_Eᵀ, G_E = [[G_v, I], [−G_r, 0]], K̄ = blockdiag(K_c, K_o).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.linalg

from mapping.grasp import grasp_matrix
from mapping.linalg import null_space


class StiffnessBlocks(NamedTuple):
    """IPC paper eq. 19: [[K1, K12], [K12ᵀ, K2]] (x_v, x_r) = w̄."""

    K1: np.ndarray  # (6, 6) K_o + G_v K_c G_vᵀ
    K12: np.ndarray  # (6, 6) −G_v K_c G_rᵀ
    K2: np.ndarray  # (6, 6) G_r K_c G_rᵀ


class ModalDamping(NamedTuple):
    """Damping by double diagonalization of (K, M) (IPC paper eqs. 22–23)."""

    D: np.ndarray  # (n, n) damping matrix, Φᵀ D Φ = diag(2 ξ ω)
    omega: np.ndarray  # (n,) undamped modal frequencies, rad/s
    modes: np.ndarray  # (n, n) Φ, M-orthonormal: Φᵀ M Φ = I, Φᵀ K Φ = diag(ω²)


def coupling_stiffness(k_c: float | np.ndarray, n_fingers: int) -> np.ndarray:
    """K_c = blockdiag(k_c1 I₃, …, k_cN I₃) (3N, 3N) of isotropic coupling springs (IPC
    paper eq. 12); ``k_c`` one value for all fingers or one per finger, N/m."""
    k = np.broadcast_to(np.asarray(k_c, dtype=float), (n_fingers,))
    return np.diag(np.repeat(k, 3))


def object_spring_stiffness(k_t: float | np.ndarray, k_r: float | np.ndarray) -> np.ndarray:
    """K_o = blockdiag(K_t, K_r) (6, 6), diagonal (IPC paper Table II form)."""
    kt = np.broadcast_to(np.asarray(k_t, dtype=float), (3,))
    kr = np.broadcast_to(np.asarray(k_r, dtype=float), (3,))
    return np.diag(np.concatenate([kt, kr]))


def stiffness_blocks(K_o: np.ndarray, K_c: np.ndarray, G_v: np.ndarray,
                     G_r: np.ndarray) -> StiffnessBlocks:
    """The blocks of G_E K̄ G_Eᵀ (IPC paper eqs. 18–19)."""
    return StiffnessBlocks(K_o + G_v @ K_c @ G_v.T, -G_v @ K_c @ G_r.T, G_r @ K_c @ G_r.T)


def effective_stiffness(K_o: np.ndarray, K_c: np.ndarray, G_v: np.ndarray,
                        G_r: np.ndarray) -> np.ndarray:
    """K_eff = K2 − K12ᵀ K1⁻¹ K12 (6, 6): the real object's stiffness to an external wrench,
    w_ext = K_eff x_r, the virtual object at its static equilibrium (IPC paper eq. 20)."""
    K1, K12, K2 = stiffness_blocks(K_o, K_c, G_v, G_r)
    K = K2 - K12.T @ np.linalg.solve(K1, K12)
    return 0.5 * (K + K.T)


def object_spring(K_eff: np.ndarray, K_c: np.ndarray, G_v: np.ndarray,
                  G_r: np.ndarray) -> np.ndarray:
    """K_o = K12 (K2 − K_eff)⁻¹ K12ᵀ − G_v K_c G_vᵀ (6, 6): the object spring that gives the
    wanted K_eff (IPC paper eq. 21). K_eff must stay below K2 (the coupling springs alone, an
    upper bound) for K_o to be positive definite."""
    _, K12, K2 = stiffness_blocks(np.zeros((6, 6)), K_c, G_v, G_r)
    K = K12 @ np.linalg.solve(K2 - K_eff, K12.T) - G_v @ K_c @ G_v.T
    return 0.5 * (K + K.T)


def coupling_map(G_v: np.ndarray) -> np.ndarray:
    """G_D = [[G_v, I₆], [−I₃N, 0]] (6 + 3N, 3N + 6): (w_v; f_f) = G_D (f_c; w_vo) (IPC paper
    eq. 8)."""
    n = G_v.shape[1]
    G_D = np.zeros((6 + n, n + 6))
    G_D[:6, :n] = G_v
    G_D[:6, n:] = np.eye(6)
    G_D[6:, :n] = -np.eye(n)
    return G_D


def closed_loop_stiffness(K_o: np.ndarray, K_c: np.ndarray, G_v: np.ndarray) -> np.ndarray:
    """K = G_D K̄ G_Dᵀ (6 + 3N, 6 + 3N) in the state x = (x_v, p_f) (IPC paper eq. 14)."""
    G_D = coupling_map(G_v)
    n = K_c.shape[0]
    K_bar = np.zeros((n + 6, n + 6))
    K_bar[:n, :n] = K_c
    K_bar[n:, n:] = K_o
    K = G_D @ K_bar @ G_D.T
    return 0.5 * (K + K.T)


def modal_damping(K: np.ndarray, M: np.ndarray, xi: float) -> ModalDamping:
    """D = M Φ diag(2 ξ ω) Φᵀ M from the generalized eigenproblem K Φ = M Φ diag(ω²), so that
    every mode of M ẍ + D ẋ + K x = 0 has the damping ratio ξ (IPC paper eqs. 22–23, double
    diagonalization). K symmetric positive (semi)definite, M symmetric positive definite."""
    lam, Phi = scipy.linalg.eigh(K, M)
    omega = np.sqrt(np.maximum(lam, 0.0))
    MPhi = M @ Phi
    D = (MPhi * (2.0 * xi * omega)) @ MPhi.T
    return ModalDamping(0.5 * (D + D.T), omega, Phi)


def damping_inputs_map(G_v: np.ndarray, D: np.ndarray) -> np.ndarray:
    """G_D⁻¹ D (3N + 6, 6 + 3N): (f_cd; w_vod) = G_D⁻¹ D ẋ, the damping forces of the coupling
    and the object springs that inject D (IPC paper eq. 24)."""
    return np.linalg.solve(coupling_map(G_v), D)


def object_velocity(G_r: np.ndarray, pdot_f: np.ndarray) -> np.ndarray:
    """ẋ_r = (G_rᵀ)⁺ ṗ_f (6,): the real object's twist [v; ω] from the fingertip velocities
    (3N,), the least-squares rigid motion of the contact points (IPC paper eq. 25)."""
    return np.linalg.lstsq(G_r.T, pdot_f, rcond=None)[0]


def internal_force_direction(points_Ns: np.ndarray, inward_Ns: np.ndarray,
                             center_Ns: np.ndarray) -> np.ndarray:
    """e (3N,), ‖e‖ = 1: the inward directions projected on the null space of G_r (the
    squeeze that needs no net wrench; slave_hand.grasp_acquisition.grip_shares)."""
    N = null_space(grasp_matrix(points_Ns, center_Ns))
    e = N @ (N.T @ inward_Ns.reshape(-1))
    norm = np.linalg.norm(e)
    if norm < 1e-9:
        raise ValueError("ipc: the contacts allow no squeezing grasp")
    return e / norm
