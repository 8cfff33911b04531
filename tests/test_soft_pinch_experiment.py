"""The paper's pinch experiment (soft-finger pinching §IV) in the MuJoCo simulator, checked
against an independent integration of the paper's equations of motion, and the paper's
claims about its result.

The reference integrates the paper's form directly with scipy: the deformation from eq. 5
(Δx_i = r_i + w_i − σ_i r_Xᵀ(x_0i − x)), its potential's gradient as the normal force, and
the rolling constraint written as eq. 3 (dY_i/dt = σ_i (r_i − Δx_i)(q̇_i − θ̇)) with a
Lagrange multiplier; nothing of slave_hand's contact code is used.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mapping.soft_pinch import SIGMA, PinchController, PinchGains
from slave_hand.pinch_experiment import run_pinch, settle_time, step_cost_us, summarize
from slave_hand.pinch_sim import PinchSim

GAINS = PinchGains()
DURATION = 0.3


def _reference(duration: float):
    sim = PinchSim()
    g = sim.geometry
    ctrl = PinchController(g, GAINS)
    K, xi = sim.stiffness, sim.viscosity
    M = np.diag([6.66e-6, 6.66e-6, 0.03, 0.03, 7.5e-6])
    ell, r, w = g.link_length, g.tip_radius, g.half_width

    def geometry(X):
        q, o, th = X[:2], X[2:4], X[4]
        rx, ry = np.array([math.cos(th), math.sin(th)]), np.array([-math.sin(th), math.cos(th)])
        out = []
        for i in range(2):
            c = g.bases[i] + ell * np.array([math.cos(q[i]), math.sin(q[i])])
            J0 = ell * np.array([-math.sin(q[i]), math.cos(q[i])])
            dx = r[i] + w[i] - SIGMA[i] * (rx @ (c - o))
            # ∂Δx_i/∂X (eq. 5), and dY_i/dt − σ_i (r_i − Δx_i)(q̇_i − θ̇) = C_i V (eq. 3)
            grad = np.zeros(5)
            grad[i] = -SIGMA[i] * (rx @ J0)
            grad[2:4] = SIGMA[i] * rx
            grad[4] = -SIGMA[i] * (ry @ (c - o))
            C = np.zeros(5)
            C[i] = ry @ J0 - SIGMA[i] * (r[i] - dx)
            C[2:4] = -ry
            C[4] = -(rx @ (c - o)) + SIGMA[i] * (r[i] - dx)
            out.append((dx, grad, C))
        return out

    def rhs(t, s):
        X, V = s[:5], s[5:]
        geo = geometry(X)
        dx = np.array([geo[0][0], geo[1][0]])
        Q = np.zeros(5)
        Q[:2] = ctrl.torque(t, X[:2], V[:2], X[4], dx)
        for d, grad, _ in geo:
            rate = grad @ V
            f = max(K * d * d + xi * d * rate, 0.0) if d > 0 else 0.0
            Q -= f * grad
        C = np.array([geo[0][2], geo[1][2]])
        eps = 1e-7
        C2 = np.array([c for *_, c in geometry(X + eps * V)])
        Cdot_v = (C2 - C) / eps @ V
        Minv = np.linalg.inv(M)
        lam = np.linalg.solve(C @ Minv @ C.T, -(C @ Minv @ Q) - Cdot_v - 400.0 * (C @ V))
        return np.concatenate([V, Minv @ (Q + C.T @ lam)])

    s0 = np.concatenate([sim.d.qpos.copy(), np.zeros(5)])
    sol = solve_ivp(rhs, (0.0, duration), s0, method="RK45", rtol=1e-9, atol=1e-12,
                    max_step=5e-5, dense_output=True)
    assert sol.success

    def sample(t):
        X = sol.sol(t)[:5]
        geo = geometry(X)
        return X, np.array([K * max(geo[i][0], 0.0) ** 2 for i in range(2)])

    return sample


@pytest.fixture(scope="module")
def trace_1khz():
    return run_pinch(DURATION, control_period=1e-3, physics_dt=1e-3)


@pytest.mark.slow
def test_the_simulator_follows_the_independent_integration():
    """MuJoCo (control and physics at 0.1 ms) against scipy's RK45 on the paper's form."""
    sample = _reference(DURATION)
    trace = run_pinch(DURATION, control_period=1e-4, physics_dt=1e-4)
    err_theta = err_f = err_x = 0.0
    for k in range(0, trace.t.size, 10):
        X, f = sample(trace.t[k])
        err_theta = max(err_theta, abs(trace.pose[k, 2] - X[4]))
        err_x = max(err_x, float(np.abs(trace.pose[k, :2] - X[2:4]).max()))
        # the reference's elastic part; the trace's viscous part is removed for the comparison
        elastic = 150000.0 * np.maximum(trace.dx[k], 0.0) ** 2
        err_f = max(err_f, float(np.abs(elastic - f).max()))
    assert err_theta < 2e-3  # rad, θ_d = 0.1
    assert err_x < 2e-4  # m
    assert err_f < 0.05  # N, peak 3.5 N


def test_one_khz_physics_is_enough(trace_1khz):
    """The 1 kHz physics step against 10 kHz (same 1 kHz control). The stiff tips (normal
    mode ~60 Hz) make the 1 ms step's first-touch transient run ahead (0.31 N at 6 ms,
    docs/soft_pinch.md); after it, and for the paper's figures, 1 kHz is enough."""
    fine = run_pinch(DURATION, control_period=1e-3, physics_dt=1e-4)
    late = trace_1khz.t > 0.02
    assert np.abs(trace_1khz.f - fine.f)[late].max() < 0.1  # N
    assert trace_1khz.f.max() == pytest.approx(fine.f.max(), rel=0.05)  # peak 3.5 N
    a, b = summarize(trace_1khz, GAINS), summarize(fine, GAINS)
    assert np.allclose(a.force_settle_s, b.force_settle_s, atol=1.5e-3)
    assert a.angle_settle_s == pytest.approx(b.angle_settle_s, abs=1.5e-3)
    assert np.abs(trace_1khz.pose[:, 2] - fine.pose[:, 2]).max() < 2e-3  # rad
    assert np.abs(trace_1khz.slip).max() < 1e-4  # m/s at the start of each control period


def test_the_contact_forces_reach_f_d_within_0_06_s(trace_1khz):
    """Paper: f_1, f_2 converge to f_d in 0.06 s (Figs. 2, 3); here within 5 %."""
    result = summarize(trace_1khz, GAINS)
    assert max(result.force_settle_s) <= 0.06
    assert np.allclose(result.final_force, GAINS.f_d, rtol=0.01)


def test_the_tips_stay_in_contact_throughout(trace_1khz):
    """Paper: Δx_i > 0 during the whole manipulation (Figs. 5, 6)."""
    assert summarize(trace_1khz, GAINS).min_dx_m > 0.0
    assert np.all(np.abs(trace_1khz.along_face) < 0.025)  # contacts stay on the 50 mm faces


def test_the_object_angle_converges_to_theta_d():
    """The convergence the paper proves (eq. 23): θ → θ_d, f_i → f_d."""
    trace = run_pinch(0.6, control_period=1e-3, physics_dt=1e-3)
    assert trace.pose[-1, 2] == pytest.approx(GAINS.theta_d, rel=0.01)
    assert np.allclose(trace.f[-1], GAINS.f_d, rtol=0.01)


@pytest.mark.xfail(strict=True, reason="measured 0.273 s (first reached at 0.155 s, 10 % "
                   "overshoot); no choice of r, q0, θ_d, ξ̄ reaches 0.12 s: docs/soft_pinch.md, "
                   "'The free parameters against the paper's two figures'")
def test_the_object_angle_reaches_theta_d_within_0_12_s(trace_1khz):
    """Paper: θ converges to θ_d in 0.12 s (Fig. 4); here within 5 %."""
    assert summarize(trace_1khz, GAINS).angle_settle_s <= 0.12


def test_the_rotation_loop_is_one_damped_degree_of_freedom(trace_1khz):
    """At the start the stiff tips (Δx fixed) and the rolling constraints (eq. 3) leave one
    motion V of (q_1, q_2, x, y, θ); along it eq. 13 is the spring (w_1 + w_2)K_θ with the
    joint damping c Σ(dq_i/dθ)² on the inertia Vᵀ M V per unit θ. That second-order loop
    predicts the measured overshoot and peak time (docs/soft_pinch.md, 'The free parameters
    against the paper's two figures': why no choice of the free values reaches 0.12 s)."""
    sim = PinchSim()
    v = np.linalg.svd(np.vstack([sim.B, sim.A]))[2][-1]
    v = v / v[4]  # per radian of θ
    inertia = v @ np.diag([6.66e-6, 6.66e-6, 0.03, 0.03, 7.5e-6]) @ v
    k = GAINS.k_theta * sim.geometry.half_width.sum()
    zeta = GAINS.damping * (v[0] ** 2 + v[1] ** 2) / (2.0 * math.sqrt(k * inertia))
    w_d = math.sqrt(k / inertia) * math.sqrt(1.0 - zeta * zeta)
    overshoot = math.exp(-zeta * math.pi / math.sqrt(1.0 - zeta * zeta))  # 10.0 %
    theta = trace_1khz.pose[:, 2]
    assert theta.max() / GAINS.theta_d - 1.0 == pytest.approx(overshoot, abs=0.01)  # 9.6 %
    t_peak = float(trace_1khz.t[np.argmax(theta)])  # 0.211 s
    assert t_peak == pytest.approx(GAINS.t_switch + math.pi / w_d, abs=0.005)


def test_settle_time_can_fail():
    t = np.linspace(0, 1, 11)
    assert settle_time(t, np.ones(11), 1.0, 0.05) == 0.0
    assert settle_time(t, np.r_[np.zeros(5), np.ones(6)], 1.0, 0.05) == pytest.approx(0.5)
    assert settle_time(t, np.zeros(11), 1.0, 0.05) == float("inf")


def test_step_cost_is_measured():
    assert 0.0 < step_cost_us(200) < 5000.0
