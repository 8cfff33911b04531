"""Energy exchanged at a port over one sample, and its split into input and output energy.

Master port: the fingertip forces held over a sample and the measured displacement,
ΔE = Σ_i f_i(k-1)ᵀ (p_i(k) - p_i(k-1)), exact for a zero-order-held force (docs/passivity.md).
Slave port: the joint-impedance spring τ = K (q_ref - q) whose reference the slave controller
moves; a reference step Δ with q fixed changes the spring energy by exactly
ΔV = (q_ref - q)ᵀ K Δ + ½ Δᵀ K Δ, the energy the controller injects into the hand.

Compiled kernels (numba), shared by the layers' cycle kernels.
"""

from __future__ import annotations

import numpy as np

from mapping.jit import njit
from passivity.layout import FLOW

F = FLOW


@njit(cache=True)
def zoh_work_into(f_held: np.ndarray, p_prev: np.ndarray, p: np.ndarray,
                  dp: np.ndarray) -> float:
    """dp = p(k) - p(k-1); returns Σ_i f_i(k-1)ᵀ dp_i, the held forces' work, J (rows)."""
    total = 0.0
    for i in range(p.shape[0]):
        row = 0.0
        for j in range(p.shape[1]):
            dp[i, j] = p[i, j] - p_prev[i, j]
            row += f_held[i, j] * dp[i, j]
        total += row
    return total


def zoh_work(f_held: np.ndarray, p_prev: np.ndarray, p: np.ndarray) -> float:
    """Work of the held forces on the port over one sample, Σ f(k-1)ᵀ(p(k) - p(k-1)), J."""
    f_held, p_prev, p = (np.ascontiguousarray(np.atleast_2d(a), dtype=np.float64)
                         for a in (f_held, p_prev, p))
    return zoh_work_into(f_held, p_prev, p, np.empty_like(p))


@njit(cache=True)
def spring_terms(k_q: np.ndarray, e_q: np.ndarray, dq: np.ndarray) -> tuple[float, float]:
    """(Ke)ᵀΔ and ½ΔᵀKΔ for a joint stiffness K given flat: its diagonal (n,) or the
    symmetric matrix (n·n,) row by row; e = q_ref - q, Δ the reference step."""
    n = dq.shape[0]
    lin = quad = 0.0
    if k_q.shape[0] == n:
        for i in range(n):
            lin += k_q[i] * e_q[i] * dq[i]
            quad += dq[i] * (k_q[i] * dq[i])
    else:
        for i in range(n):
            ke = kd = 0.0
            for j in range(n):
                ke += k_q[i * n + j] * e_q[j]
                kd += k_q[i * n + j] * dq[j]
            lin += ke * dq[i]
            quad += dq[i] * kd
    return lin, 0.5 * quad


def reference_work(k_q: np.ndarray, e_q: np.ndarray, dq_ref: np.ndarray) -> float:
    """Energy a reference step injects into the spring: eᵀKΔ + ½ΔᵀKΔ, e = q_ref - q, J."""
    lin, quad = spring_terms(np.ascontiguousarray(k_q, dtype=np.float64).ravel(),
                             np.ascontiguousarray(e_q, dtype=np.float64),
                             np.ascontiguousarray(dq_ref, dtype=np.float64))
    return lin + quad


@njit(cache=True)
def flow_add(s: np.ndarray, delivered_j: float) -> None:
    """Book one sample into an EnergyFlow state: positive is output, negative input energy."""
    if delivered_j >= 0.0:
        s[F.out_j] += delivered_j
    else:
        s[F.in_j] -= delivered_j


class EnergyFlow:
    """Cumulative output (delivered to the port) and input (absorbed from it) energy, J.

    ``s``: layout.FLOW (a view into a larger state array when given one).
    """

    def __init__(self, s: np.ndarray | None = None) -> None:
        self.s = FLOW.new() if s is None else s

    @property
    def out_j(self) -> float:
        return float(self.s[F.out_j])

    @property
    def in_j(self) -> float:
        return float(self.s[F.in_j])
