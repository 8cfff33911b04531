"""Master-side mapping: G_m#, N(G_m), Δu_m = (G_mᵀ)# Δp_m, and the backward map's signs."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mapping.grasp import grasp_matrix
from mapping.master_mapping import (
    limit_forces,
    master_contact_forces,
    master_grasp,
    object_increment,
    rendered_forces,
    rotate_wrench,
)
from mapping.virtual_object import master_object_increment, master_virtual_object

RNG = np.random.default_rng(3)
P1, P2 = np.array([0.004, -0.028, 0.003]), np.array([-0.002, 0.031, 0.012])
E = (P2 - P1) / np.linalg.norm(P2 - P1)


def test_closed_form_pinv_and_null_space_match_the_svd_of_the_grasp_matrix():
    for _ in range(20):
        p1, p2 = RNG.normal(size=3) * 0.03, RNG.normal(size=3) * 0.03
        mg = master_grasp(p1, p2)
        G = grasp_matrix(np.vstack([p1, p2]), 0.5 * (p1 + p2))
        assert np.allclose(mg.G_pinv, np.linalg.pinv(G), rtol=1e-9, atol=1e-9)
        assert np.allclose(G @ mg.n_squeeze, 0.0, atol=1e-12)
        assert np.linalg.norm(mg.n_squeeze) == pytest.approx(1.0)
        assert mg.n_squeeze[:3] @ (p2 - p1) > 0  # thumb pushes toward the index
    with pytest.raises(ValueError):
        master_grasp(P1, P1)


def test_object_increment_is_the_rigid_motion_of_the_two_points():
    mg = master_grasp(P1, P2)
    do = np.array([1e-4, -2e-4, 3e-4])
    dphi = np.array([2e-3, -1e-3, 1.5e-3])
    dphi_perp = dphi - (dphi @ E) * E  # spin about p2 − p1 is not observable
    R = Rotation.from_rotvec(dphi).as_matrix()
    o = 0.5 * (P1 + P2)
    q1, q2 = (o + do + R @ (p - o) for p in (P1, P2))
    du = object_increment(mg, np.concatenate([q1 - P1, q2 - P2]))
    assert np.allclose(du[:3], do, atol=1e-12)
    assert np.allclose(du[3:], dphi_perp, atol=1e-5)  # first order in the small rotation
    ref = master_object_increment(master_virtual_object(P1, P2), master_virtual_object(q1, q2))
    assert np.allclose(du, ref, atol=1e-5)


@pytest.mark.parametrize("xi", [0.5, 2.0, 7.0])
def test_pure_squeeze_renders_equal_and_opposite_forces_resisting_the_squeeze(xi):
    mg = master_grasp(P1, P2)
    f = rendered_forces(mg, np.zeros(6), xi, scale=1.0, max_force_n=12.0)
    assert np.allclose(f[0], -f[1])
    assert np.allclose(np.cross(f[0], E), 0.0, atol=1e-12)  # along p2 − p1
    assert f[0] @ E == pytest.approx(-xi / np.sqrt(2))  # thumb pushed away from index
    assert np.linalg.norm(np.concatenate(f)) == pytest.approx(xi)  # ‖N_Gm ξ‖ = ξ
    lam = master_contact_forces(mg, np.zeros(6), xi)
    G = grasp_matrix(np.vstack([P1, P2]), 0.5 * (P1 + P2))
    assert np.allclose(G @ lam, 0.0, atol=1e-12)  # internal: no net wrench


def test_pure_force_renders_equal_forces_on_both_fingers_opposite_to_the_slave_push():
    mg = master_grasp(P1, P2)
    w_s = np.array([0.0, 0.0, 0.49, 0.0, 0.0, 0.0])  # slave fingers hold a 50 g cube up
    f = rendered_forces(mg, w_s, 0.0, scale=2.0, max_force_n=12.0)
    assert np.allclose(f[0], f[1])
    assert np.allclose(f[0], [0.0, 0.0, -0.49])  # the operator feels it heavy: 2 × ½ × w


def test_moment_is_rendered_as_a_couple_and_walls_add_unscaled():
    mg = master_grasp(P1, P2)
    m = np.array([0.01, -0.02, 0.005])
    f = rendered_forces(mg, np.concatenate([np.zeros(3), m]), 0.0, 1.0, 12.0)
    r1, r2 = P1 - mg.o_m, P2 - mg.o_m
    m_rendered = np.cross(r1, f[0]) + np.cross(r2, f[1])
    assert np.allclose(f[0] + f[1], 0.0, atol=1e-12)
    assert np.allclose(m_rendered, -(m - (m @ E) * E))  # minus its renderable part
    wall = np.array([0.0, 0.0, -2.0, 0.0, 0.0, 0.0])
    f = rendered_forces(mg, np.zeros(6), 0.0, scale=5.0, max_force_n=12.0, w_env=wall)
    assert np.allclose(f[0], [0.0, 0.0, -1.0]) and np.allclose(f[1], [0.0, 0.0, -1.0])


def test_limits_scale_both_fingers_together():
    mg = master_grasp(P1, P2)
    w_s = np.array([10.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    f = rendered_forces(mg, w_s, 20.0, scale=1.0, max_force_n=6.0)
    free = rendered_forces(mg, w_s, 20.0, scale=1.0, max_force_n=1e9)
    norms = [np.linalg.norm(f[0]), np.linalg.norm(f[1])]
    assert max(norms) == pytest.approx(6.0)
    k = 6.0 / max(np.linalg.norm(free[0]), np.linalg.norm(free[1]))
    assert np.allclose(f[0], k * free[0]) and np.allclose(f[1], k * free[1])
    small = np.ones((2, 3))
    out = np.empty((2, 3))
    limit_forces(small, 12.0, out)
    assert np.array_equal(out, small)  # under the limit: untouched
    with pytest.raises(ValueError):
        master_contact_forces(mg, np.zeros(6), -1.0)


def test_rotate_wrench_rotates_force_and_moment():
    R = Rotation.from_rotvec([0.0, 0.0, np.pi / 2]).as_matrix()
    w = np.empty(6)
    rotate_wrench(R, np.array([1.0, 0, 0, 0, 2.0, 0]), w)
    assert np.allclose(w, [0, 1.0, 0, -2.0, 0, 0])
