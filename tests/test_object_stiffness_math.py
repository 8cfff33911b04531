"""The R2 paper's fingertip and object stiffness math (mapping/object_stiffness.py)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from mapping.grasp import grasp_matrix
from mapping.object_stiffness import (
    centre_internal_forces,
    contact_plane_centre,
    fingertip_setpoints,
    fingertip_torque,
    fit_object_pose,
    grip_distribution,
    joint_limit_torque,
    object_stiffness_matrix,
    pose_error,
)

seeds = st.integers(0, 2**32 - 1)


def _triangle_grasp(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Three contacts on a random plane around a centre inside their triangle, with inward
    normals tilted up to 30° off the direction towards the centre."""
    while True:
        p = rng.normal(0.0, 0.02, (3, 3))
        area = np.linalg.norm(np.cross(p[1] - p[0], p[2] - p[0])) / 2
        if area > 1e-4:
            break
    weights = rng.uniform(0.15, 1.0, 3)
    o = (weights / weights.sum()) @ p
    inward = o - p
    inward /= np.linalg.norm(inward, axis=1)[:, None]
    tilt = rng.normal(0.0, 1.0, (3, 3))
    tilt -= np.einsum("ij,ij->i", tilt, inward)[:, None] * inward
    tilt /= np.linalg.norm(tilt, axis=1)[:, None]
    angle = rng.uniform(0.0, np.radians(30.0), 3)[:, None]
    normals = np.cos(angle) * inward + np.sin(angle) * tilt
    return p, o, normals


def test_fingertip_torque_is_the_virtual_work_dual():
    """τ = Jᵀ K_x (x_d − x) (R2 paper eq. 5): τᵀ δq equals the work f_xᵀ (J δq) of the force of
    eq. 4 for every joint motion δq."""
    rng = np.random.default_rng(1)
    J, K = rng.normal(size=(3, 3)), np.diag([200.0, 300.0, 400.0])
    x, x_d = rng.normal(size=3), rng.normal(size=3)
    tau = fingertip_torque(J, K, x_d, x)
    f = K @ (x_d - x)
    for dq in rng.normal(size=(5, 3)):
        assert tau @ dq == pytest.approx(f @ (J @ dq))


def test_joint_limit_torque_repels_within_the_zone_only():
    """R2 paper eq. 8 with k = 10 N·m/rad, δ = 0.1 rad on a 0..1.3 rad joint: zero in the
    middle, −k·depth near the upper limit, +k·depth near the lower one (pushing away)."""
    q_min, q_max, k, delta = np.zeros(5), np.full(5, 1.3), 10.0, 0.1
    q = np.array([0.6, 1.25, 1.3, 0.05, 0.0])
    tau = joint_limit_torque(q, q_min, q_max, k, delta)
    np.testing.assert_allclose(tau, [0.0, -0.5, -1.0, 0.5, 1.0])
    # grows monotonically while the joint nears either limit, zero outside the zone
    upper = joint_limit_torque(np.linspace(1.0, 1.3, 31), q_min[:1], q_max[:1], k, delta)
    assert np.all(np.diff(upper) <= 0.0) and upper[0] == 0.0 and upper[-1] < 0.0
    lower = joint_limit_torque(np.linspace(0.3, 0.0, 31), q_min[:1], q_max[:1], k, delta)
    assert np.all(np.diff(lower) >= 0.0) and lower[0] == 0.0 and lower[-1] > 0.0


def test_pose_error_of_a_known_displacement():
    pose = np.array([0.01, 0.02, 0.03, 1.0, 0.0, 0.0, 0.0])
    goal = pose.copy()
    goal[:3] += [0.001, -0.002, 0.0]
    goal[3:] = Rotation.from_rotvec([0.0, 0.0, 0.1]).as_quat(scalar_first=True)
    np.testing.assert_allclose(pose_error(goal, pose), [0.001, -0.002, 0.0, 0.0, 0.0, 0.1],
                               atol=1e-12)
    K = object_stiffness_matrix(300.0, 0.3)
    np.testing.assert_allclose(np.diag(K), [300.0] * 3 + [0.3] * 3)


def test_planar_ball_grasp_meets_the_printed_constraint():
    """The paper's planar case: a 57 mm racquetball held by thumb and two fingers in a plane
    parallel to the palm. Each internal force satisfies eq. 11, (y_i − y_o) f_x − (x_i − x_o)
    f_y = 0, the set is balanced (eq. 12), and with f_grip,min = 0.5 (Table II, disturbance
    case) no fingertip presses less than 0.5 under a lateral object force."""
    r, o = 0.057, np.array([0.0, 0.0, 0.0])
    angles = np.radians([0.0, 150.0, 215.0])  # thumb, index, middle
    p = np.stack([r * np.cos(angles), r * np.sin(angles), np.zeros(3)], axis=1)
    n = centre_internal_forces(p, o).reshape(3, 3)
    for (x, y, _), (fx, fy, fz) in zip(p - o, n, strict=True):
        assert y * fx - x * fy == pytest.approx(0.0, abs=1e-12)
        assert fz == pytest.approx(0.0, abs=1e-12)
    G = grasp_matrix(p, o)
    np.testing.assert_allclose(G @ n.reshape(-1), 0.0, atol=1e-12)
    w = np.array([0.4, -0.3, 0.0, 0.0, 0.0, 0.0])
    grip = grip_distribution(G, w, n.reshape(-1), -(p - o) / r, grip=0.0, f_min=0.5)
    assert grip.normal_forces.min() == pytest.approx(0.5)
    np.testing.assert_allclose(G @ grip.forces.reshape(-1), w, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(seeds)
def test_internal_forces_are_balanced_and_through_the_centre(seed):
    """G n = 0 (no net object force or moment), each f_i on the line p_i → o, squeezing."""
    rng = np.random.default_rng(seed)
    p, o, _ = _triangle_grasp(rng)
    normal = np.cross(p[1] - p[0], p[2] - p[0])
    o_off = o + rng.normal(0.0, 1e-3) * normal / np.linalg.norm(normal)  # off their plane
    centre = contact_plane_centre(p, o_off)
    np.testing.assert_allclose(centre, o, atol=1e-12)
    n = centre_internal_forces(p, centre)
    assert np.linalg.norm(n) == pytest.approx(1.0)
    np.testing.assert_allclose(grasp_matrix(p, o_off) @ n, 0.0, atol=1e-12)
    f = n.reshape(3, 3)
    r = centre - p
    np.testing.assert_allclose(np.cross(r, f), 0.0, atol=1e-12)
    assert (np.einsum("ij,ij->i", r, f) > 0.0).all()


def test_a_centre_outside_the_contacts_cannot_be_squeezed():
    p = np.array([[0.0, 0.0, 0.0], [0.02, 0.0, 0.0], [0.0, 0.02, 0.0]])
    with pytest.raises(ValueError, match="pull"):
        centre_internal_forces(p, np.array([0.03, 0.03, 0.0]))
    with pytest.raises(ValueError, match="plane"):
        centre_internal_forces(p, np.array([0.005, 0.005, 0.01]))


@settings(max_examples=60, deadline=None)
@given(seeds, st.floats(0.0, 2.0), st.floats(0.1, 1.0))
def test_grip_distribution_gives_the_wrench_and_the_minimum_grip(seed, grip, f_min):
    """For any commanded wrench the fingertip forces give exactly that object wrench
    (w = G f_c, R2 paper eqs. 10, 13), every normal force is ≥ f_grip,min, and λ is the
    smallest that does so (found independently by bisection) unless the grip asks more."""
    rng = np.random.default_rng(seed)
    p, o, normals = _triangle_grasp(rng)
    G = grasp_matrix(p, o)
    n = centre_internal_forces(p, contact_plane_centre(p, o))
    w = np.concatenate([rng.normal(0.0, 1.0, 3), rng.normal(0.0, 0.02, 3)])
    d = grip_distribution(G, w, n, normals, grip, f_min)
    np.testing.assert_allclose(G @ d.forces.reshape(-1), w, atol=1e-9)
    np.testing.assert_allclose(np.einsum("ij,ij->i", d.forces, normals), d.normal_forces)
    assert d.normal_forces.min() >= f_min - 1e-9
    assert d.lam == pytest.approx(max(np.sqrt(3.0) * grip, d.lam_min))
    np.testing.assert_allclose(np.linalg.norm(d.internal), 1.0)

    def least_normal(lam: float) -> float:
        return float(np.einsum("ij,ij->i", d.forces + (lam - d.lam) * d.internal,
                               normals).min())

    lo, hi = -100.0, 100.0
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if least_normal(mid) >= f_min else (mid, hi)
    assert d.lam_min == pytest.approx(hi, abs=1e-9)
    if np.sqrt(3.0) * grip > d.lam_min:  # the grip asks more: the least-loaded tip has more
        assert d.normal_forces.min() > f_min
        internal = d.lam * d.internal  # the internal part is the asked grip, RMS per tip
        assert np.sqrt(np.mean(np.sum(internal**2, axis=1))) == pytest.approx(grip)


def test_setpoints_realise_the_force_and_stop_at_the_centre():
    """x_d = x + K_x⁻¹ f (eq. 14); a force that would carry x_d past the centre is capped."""
    x = np.array([[0.015, 0.0, 0.0], [-0.015, 0.0, 0.0]])
    K = 1000.0 * np.eye(3)
    f = np.array([[-2.0, 0.5, 0.0], [1.0, 0.0, -0.3]])
    x_d = fingertip_setpoints(x, f, K, np.zeros(3))
    np.testing.assert_allclose((x_d - x) @ K, f)
    big = np.array([[-40.0, 0.0, 0.0], [40.0, 0.0, 0.0]])  # 40 mm towards a 15 mm centre
    np.testing.assert_allclose(fingertip_setpoints(x, big, K, np.zeros(3)), 0.0, atol=1e-15)


@settings(max_examples=40, deadline=None)
@given(seeds)
def test_object_pose_from_the_fingertips(seed):
    """The rigid fit recovers any pose from the start contact points moved with the object."""
    rng = np.random.default_rng(seed)
    p, _, _ = _triangle_grasp(rng)
    R = Rotation.from_rotvec(rng.normal(0.0, 0.5, 3))
    t = rng.normal(0.0, 0.05, 3)
    pose = fit_object_pose(p, R.apply(p) + t)
    np.testing.assert_allclose(pose[:3], t, atol=1e-12)
    err = Rotation.from_quat(pose[3:], scalar_first=True) * R.inv()
    assert err.magnitude() < 1e-9
