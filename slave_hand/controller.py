"""Joint impedance of the actuated joints, run at the physics rate.

τ = sat(K_q (q_ref − q) − D_q q̇ + Cᵀ g(q)), saturated at the actuator torque limits
(telemanipulation §II: Δτ = K_q (Δq_ref − Δq)); the gravity term comes from the controller's
own Pinocchio model, as on the real hand.
"""

from __future__ import annotations

import numpy as np

from mapping.jit import njit
from slave_hand.model import coupled_torque_kernel


@njit(cache=True)
def impedance_kernel(
    kq: np.ndarray, dq: np.ndarray, tau_max: np.ndarray, q_ref: np.ndarray, q: np.ndarray,
    qdot: np.ndarray, idx: np.ndarray, C: np.ndarray, g: np.ndarray, tau_gravity: np.ndarray,
    out: np.ndarray,
) -> None:
    """τ_g = Cᵀ g into ``tau_gravity``, then out_j = sat(kq_j (q_ref_j − q_i) − dq_j q̇_i + τ_g,j),
    i = idx_j, |out_j| ≤ τ_max,j."""
    coupled_torque_kernel(C, g, tau_gravity)
    for j in range(out.size):
        i = idx[j]
        tau = kq[j] * (q_ref[j] - q[i]) - dq[j] * qdot[i] + tau_gravity[j]
        out[j] = min(max(tau, -tau_max[j]), tau_max[j])


class JointImpedance:
    """Diagonal joint stiffness and damping with gravity compensation and saturation."""

    def __init__(self, kq: float | np.ndarray, dq: float | np.ndarray, tau_max: np.ndarray):
        self.tau_max = np.ascontiguousarray(tau_max, dtype=float)
        n = self.tau_max.size
        self.kq = np.broadcast_to(np.asarray(kq, dtype=float), (n,)).copy()
        self.dq = np.broadcast_to(np.asarray(dq, dtype=float), (n,)).copy()
        self._all, self._identity = np.arange(n), np.eye(n)

    def torque(
        self, q_ref: np.ndarray, q: np.ndarray, qdot: np.ndarray, tau_gravity: np.ndarray
    ) -> np.ndarray:
        """Commanded actuator torques (N m), |τ| ≤ τ_max."""
        q_ref, q, qdot, tau_gravity = (np.ascontiguousarray(a, dtype=float)
                                       for a in (q_ref, q, qdot, tau_gravity))
        out = np.empty(self.tau_max.size)
        self.torque_into(q_ref, q, qdot, self._all, self._identity, tau_gravity,
                         np.empty_like(out), out)
        return out

    def torque_into(
        self, q_ref: np.ndarray, q: np.ndarray, qdot: np.ndarray, idx: np.ndarray,
        C: np.ndarray, g: np.ndarray, tau_gravity: np.ndarray, out: np.ndarray,
    ) -> None:
        """:meth:`torque` written into ``out`` with q and q̇ read at the entries ``idx`` (int64)
        of the full state vectors and the gravity torques τ_g = Cᵀ g of the full joints
        (written into ``tau_gravity``); float64 arrays: the per-step call."""
        impedance_kernel(self.kq, self.dq, self.tau_max, q_ref, q, qdot, idx, C, g,
                         tau_gravity, out)
