"""The IPC's physics-rate step as one compiled kernel (IPC paper eqs. 7–15, 24–25).

:func:`ipc_step_kernel` is what ``slave_hand.ipc_controller.IpcController.torque_into`` runs
every physics period: the fingertip points and velocities from the cycle's linearization
(p_f = p_f0 + J Δq, ṗ_f = J q̇), the coupling springs with their damping (f_f = K_c (p_c −
p_f) + f_cd, (f_cd; w_vod) = B ẋ with B = G_D⁻¹ D, eq. 24), one semi-implicit Euler step of
the virtual object (eq. 7: the coupling forces −f_f at the virtual contacts and the object
spring K_t, K_r towards the desired pose, eq. 11), the real object's estimate (eq. 25) and
the joint torques τ = Jᵀ (f_f + f_ff) + τ_g (eq. 15) on the grasping fingers' columns, joint
impedance on the others, all saturated at τ_max.
"""

from __future__ import annotations

import math

import numpy as np

from mapping.jit import njit, warms


@njit(cache=True)
def exp3_kernel(w0: float, w1: float, w2: float, out: np.ndarray) -> None:
    """out = exp([w]×) (3, 3), Rodrigues."""
    th2 = w0 * w0 + w1 * w1 + w2 * w2
    th = math.sqrt(th2)
    if th < 1e-8:
        a, b = 1.0 - th2 / 6.0, 0.5 - th2 / 24.0
    else:
        a, b = math.sin(th) / th, (1.0 - math.cos(th)) / th2
    out[0, 0] = 1.0 - b * (w1 * w1 + w2 * w2)
    out[1, 1] = 1.0 - b * (w0 * w0 + w2 * w2)
    out[2, 2] = 1.0 - b * (w0 * w0 + w1 * w1)
    out[0, 1] = -a * w2 + b * w0 * w1
    out[1, 0] = a * w2 + b * w0 * w1
    out[0, 2] = a * w1 + b * w0 * w2
    out[2, 0] = -a * w1 + b * w0 * w2
    out[1, 2] = -a * w0 + b * w1 * w2
    out[2, 1] = a * w0 + b * w1 * w2


@njit(cache=True)
def log3_kernel(R: np.ndarray, out: np.ndarray) -> None:
    """out = the rotation vector of R (3,), |out| ≤ π."""
    c = min(1.0, max(-1.0, 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)))
    th = math.acos(c)
    v0, v1, v2 = R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]
    if th < 1e-6:
        k = 0.5 + th * th / 12.0
    elif th < math.pi - 1e-6:
        k = 0.5 * th / math.sin(th)
    else:  # at π: the axis from the symmetric part
        k = -1.0
    if k > 0.0:
        out[0], out[1], out[2] = k * v0, k * v1, k * v2
        return
    i = 0
    if R[1, 1] > R[i, i]:
        i = 1
    if R[2, 2] > R[i, i]:
        i = 2
    a = np.empty(3)
    ai = math.sqrt(max(0.0, 0.5 * (R[i, i] + 1.0)))  # R = 2 a aᵀ − I at π
    for j in range(3):
        a[j] = ai if j == i else (R[i, j] + R[j, i]) / (4.0 * ai)
    out[0], out[1], out[2] = th * a[0], th * a[1], th * a[2]


@njit(cache=True)
def _rotate_left(w0: float, w1: float, w2: float, R: np.ndarray, tmp: np.ndarray) -> None:
    """R ← exp([w]×) R."""
    exp3_kernel(w0, w1, w2, tmp)
    out = tmp @ R
    R[:, :] = out


@njit(cache=True)
def ipc_step_kernel(
    qpos: np.ndarray, qvel: np.ndarray, act_cols: np.ndarray, q0: np.ndarray,
    p_f0: np.ndarray, J: np.ndarray, r_v: np.ndarray, p_v: np.ndarray, v_v: np.ndarray,
    w_v: np.ndarray, R_v: np.ndarray, o_r: np.ndarray, R_r: np.ndarray, p_d: np.ndarray,
    R_d: np.ndarray, B: np.ndarray, P: np.ndarray, f_ff: np.ndarray, gains: np.ndarray,
    tau_g: np.ndarray, cols: np.ndarray, others: np.ndarray, act_others: np.ndarray,
    kq: np.ndarray, dq: np.ndarray, q_ref: np.ndarray, tau_max: np.ndarray,
    out: np.ndarray,
) -> None:
    """One physics period of the IPC (module doc). ``gains`` = (k_c, k_t, k_r, m_v, i_v,
    dt); the virtual object (p_v, v_v, w_v, R_v) and the real object's estimate (o_r, R_r)
    are advanced in place; the actuated torques go into ``out``."""
    k_c, k_t, k_r, m_v, i_v, dt = gains[0], gains[1], gains[2], gains[3], gains[4], gains[5]
    n = J.shape[0]
    nf = n // 3
    dqa = np.empty(n)
    qd = np.empty(n)
    for j in range(n):
        dqa[j] = qpos[act_cols[j]] - q0[j]
        qd[j] = qvel[act_cols[j]]
    xdot = np.empty(6 + n)
    for a in range(3):
        xdot[a] = v_v[a]
        xdot[3 + a] = w_v[a]
    p_f = np.empty(n)
    for i in range(n):
        s, sd = 0.0, 0.0
        for j in range(n):
            s += J[i, j] * dqa[j]
            sd += J[i, j] * qd[j]
        p_f[i] = p_f0[i // 3, i % 3] + s
        xdot[6 + i] = sd
    # virtual contact points p_c = p_v + R_v r_i, spring and damping forces on the fingertips
    rot = np.empty((nf, 3))
    f_f = np.empty(n)
    for k in range(nf):
        for a in range(3):
            rot[k, a] = R_v[a, 0] * r_v[k, 0] + R_v[a, 1] * r_v[k, 1] + R_v[a, 2] * r_v[k, 2]
    m_b = B.shape[0]
    damp = np.empty(m_b)
    for i in range(m_b):
        s = 0.0
        for j in range(6 + n):
            s += B[i, j] * xdot[j]
        damp[i] = s
    for k in range(nf):
        for a in range(3):
            i = 3 * k + a
            f_f[i] = k_c * (p_v[a] + rot[k, a] - p_f[i]) + damp[i]
    # the virtual object: −f_f at the virtual contacts, the object spring and its damper
    force = np.zeros(3)
    moment = np.zeros(3)
    for k in range(nf):
        fx, fy, fz = -f_f[3 * k], -f_f[3 * k + 1], -f_f[3 * k + 2]
        force[0] += fx
        force[1] += fy
        force[2] += fz
        moment[0] += rot[k, 1] * fz - rot[k, 2] * fy
        moment[1] += rot[k, 2] * fx - rot[k, 0] * fz
        moment[2] += rot[k, 0] * fy - rot[k, 1] * fx
    R_err = R_d @ R_v.T
    phi = np.empty(3)
    log3_kernel(R_err, phi)
    for a in range(3):
        force[a] += k_t * (p_d[a] - p_v[a]) - damp[n + a]
        moment[a] += k_r * phi[a] - damp[n + 3 + a]
    tmp = np.empty((3, 3))
    for a in range(3):
        v_v[a] += dt / m_v * force[a]
        w_v[a] += dt / i_v * moment[a]
        p_v[a] += dt * v_v[a]
    _rotate_left(dt * w_v[0], dt * w_v[1], dt * w_v[2], R_v, tmp)
    # the real object's estimate, eq. 25
    xr = np.zeros(6)
    for i in range(6):
        s = 0.0
        for j in range(n):
            s += P[i, j] * xdot[6 + j]
        xr[i] = s
    for a in range(3):
        o_r[a] += dt * xr[a]
    _rotate_left(dt * xr[3], dt * xr[4], dt * xr[5], R_r, tmp)
    # eq. 15 and gravity on the grasping fingers, joint impedance on the others
    for j in range(n):
        s = 0.0
        for i in range(n):
            s += J[i, j] * (f_f[i] + f_ff[i])
        c = cols[j]
        t = s + tau_g[c]
        out[c] = min(max(t, -tau_max[c]), tau_max[c])
    for m in range(others.size):
        c = others[m]
        a = act_others[m]
        t = kq[c] * (q_ref[c] - qpos[a]) - dq[c] * qvel[a] + tau_g[c]
        out[c] = min(max(t, -tau_max[c]), tau_max[c])


@warms
def _warm_up() -> None:
    """The kernels once on scratch arrays of the controller's types (3 fingers)."""
    n, nf = 9, 3
    i64 = np.arange(n, dtype=np.int64)
    eye = np.eye(3)
    ipc_step_kernel(np.zeros(30), np.zeros(30), i64, np.zeros(n), np.zeros((nf, 3)),
                    np.eye(n), np.zeros((nf, 3)), np.zeros(3), np.zeros(3), np.zeros(3),
                    eye.copy(), np.zeros(3), eye.copy(), np.zeros(3), eye.copy(),
                    np.zeros((n + 6, n + 6)), np.zeros((6, n)), np.zeros(n),
                    np.array([600.0, 1000.0, 20.0, 0.1, 0.003, 1e-3]), np.zeros(15), i64,
                    np.arange(9, 15, dtype=np.int64), np.arange(9, 15, dtype=np.int64),
                    np.ones(15), np.ones(15), np.zeros(15), np.ones(15), np.zeros(15))
