"""The IPC's stiffness and damping design (mapping/ipc.py) against the IPC paper's numbers
and independent computations."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import scipy.optimize
from hypothesis import given, settings
from hypothesis import strategies as st

from mapping.grasp import grasp_matrix
from mapping.ipc import (
    closed_loop_stiffness,
    coupling_map,
    coupling_stiffness,
    damping_inputs_map,
    effective_stiffness,
    internal_force_direction,
    modal_damping,
    object_spring,
    object_spring_stiffness,
    object_velocity,
    stiffness_blocks,
)

#: IPC paper Table II.
K_T, K_R, K_C = 1000.0, 20.0, 600.0


def _tetrahedron(radius: float) -> np.ndarray:
    """Four contact points, symmetric about the object centre (the origin)."""
    return np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]) * radius / np.sqrt(3)


def _spd(rng: np.random.Generator, n: int, lo: float, hi: float) -> np.ndarray:
    Q = np.linalg.qr(rng.normal(size=(n, n)))[0]
    return (Q * rng.uniform(lo, hi, n)) @ Q.T


def test_table_ii_gives_the_papers_705_n_per_m() -> None:
    """IPC paper §IV: Table II with four fingers gives K_eff,t = diag(705, 705, 705) N/m
    (K_t in series with the four coupling springs in parallel: 1/(1/1000 + 1/2400))."""
    G = grasp_matrix(_tetrahedron(0.055), np.zeros(3))
    K_eff = effective_stiffness(object_spring_stiffness(K_T, K_R), coupling_stiffness(K_C, 4),
                                G, G)
    kt = np.diag(K_eff)[:3]
    assert np.all(np.floor(kt) == 705.0), kt
    np.testing.assert_allclose(kt, 1.0 / (1.0 / K_T + 1.0 / (4 * K_C)), rtol=1e-12)
    np.testing.assert_allclose(K_eff[:3, 3:], 0.0, atol=1e-9)  # symmetric grasp: decoupled


def test_eq21_then_eq20_returns_the_wanted_stiffness() -> None:
    G_r = grasp_matrix(_tetrahedron(0.055), np.zeros(3))
    G_v = grasp_matrix(_tetrahedron(0.05), np.zeros(3))  # virtual points 5 mm inside
    K_c = coupling_stiffness(K_C, 4)
    K_want = np.diag([705.0, 600.0, 500.0, 2.5, 2.9, 4.7])  # the paper's ball numbers
    K_o = object_spring(K_want, K_c, G_v, G_r)
    np.testing.assert_allclose(K_o, K_o.T, atol=1e-9)
    assert np.linalg.eigvalsh(K_o).min() > 0.0
    np.testing.assert_allclose(effective_stiffness(K_o, K_c, G_v, G_r), K_want, atol=1e-8)


def _equilibrium(points: np.ndarray, K_o: np.ndarray, k_c: np.ndarray,
                 w_ext: np.ndarray) -> np.ndarray:
    """The real object's pose change (δo, δφ) under w_ext, from the force balance of the
    spring network (no grasp maps): the virtual object (pose x_v) hangs on K_o from the
    origin; coupling spring i pulls its point (fixed in the virtual object) towards the real
    object's point i; rotations are finite (exp of the rotation vectors)."""

    def balance(x: np.ndarray) -> np.ndarray:
        o_v, R_v = x[:3], pin.exp3(x[3:6])
        o_r, R_r = x[6:9], pin.exp3(x[9:12])
        p_c, p_f = o_v + points @ R_v.T, o_r + points @ R_r.T
        f = k_c[:, None] * (p_c - p_f)  # on the real object's points
        out = np.empty(12)
        out[:3] = -f.sum(axis=0) - K_o[:3] @ x[:6]
        out[3:6] = -np.cross(p_c - o_v, f).sum(axis=0) - K_o[3:] @ x[:6]
        out[6:9] = f.sum(axis=0) + w_ext[:3]
        out[9:12] = np.cross(p_f - o_r, f).sum(axis=0) + w_ext[3:]
        return out

    sol = scipy.optimize.root(balance, np.zeros(12), method="hybr", tol=1e-13)
    assert np.abs(balance(sol.x)).max() < 1e-12 * max(1.0, np.abs(w_ext).max()), sol.message
    return sol.x[6:12]


def test_eq20_matches_the_spring_networks_static_equilibrium() -> None:
    rng = np.random.default_rng(3)
    points = rng.normal(scale=0.03, size=(3, 3))
    k_c = np.array([500.0, 600.0, 800.0])
    K_o = _spd(rng, 6, 5.0, 1000.0)
    G = grasp_matrix(points, np.zeros(3))
    K_eff = effective_stiffness(K_o, np.diag(np.repeat(k_c, 3)), G, G)
    for w in np.eye(6) * np.array([1e-3] * 3 + [1e-5] * 3):
        x = _equilibrium(points, K_o, k_c, w)
        np.testing.assert_allclose(K_eff @ x, w, rtol=2e-3, atol=2e-3 * np.abs(w).max())


_grasps = st.tuples(st.integers(2, 5), st.integers(0, 2**32 - 1))


@settings(max_examples=40, deadline=None)
@given(case=_grasps)
def test_round_trip_symmetry_and_series_law_on_random_grasps(case: tuple[int, int]) -> None:
    n, seed = case
    rng = np.random.default_rng(seed)
    points = rng.normal(scale=0.03, size=(n, 3))
    if n == 2:  # two point contacts cannot hold a moment about their line: add a third
        points = np.vstack([points, points.mean(axis=0) + rng.normal(scale=0.03, size=3)])
    G_r = grasp_matrix(points, points.mean(axis=0))
    if np.linalg.svd(G_r, compute_uv=False)[-1] < 1e-3:
        return  # (nearly) collinear contacts: no full-rank grasp map
    nf = points.shape[0]
    G_v = grasp_matrix(points + rng.normal(scale=2e-3, size=points.shape), points.mean(axis=0))
    K_c = coupling_stiffness(rng.uniform(100.0, 2000.0, nf), nf)
    K_o = _spd(rng, 6, 1.0, 2000.0)
    K_eff = effective_stiffness(K_o, K_c, G_v, G_r)
    np.testing.assert_allclose(K_eff, K_eff.T, atol=1e-9 * np.abs(K_eff).max())
    assert np.linalg.eigvalsh(K_eff).min() > 0.0
    _, _, K2 = stiffness_blocks(K_o, K_c, G_v, G_r)
    assert np.linalg.eigvalsh(K2 - K_eff).min() > -1e-9 * np.abs(K2).max()  # K_c's bound
    back = object_spring(K_eff, K_c, G_v, G_r)
    np.testing.assert_allclose(back, K_o, rtol=1e-6, atol=1e-6 * np.abs(K_o).max())
    # virtual points on the real ones: K_o in series with the coupling springs' G K_c Gᵀ
    series = np.linalg.inv(np.linalg.inv(K_o) + np.linalg.inv(G_r @ K_c @ G_r.T))
    np.testing.assert_allclose(effective_stiffness(K_o, K_c, G_r, G_r), series,
                               rtol=1e-6, atol=1e-6 * np.abs(series).max())


@pytest.mark.parametrize("xi", [0.3, 0.7, 1.0])
def test_modal_damping_gives_every_mode_the_damping_ratio(xi: float) -> None:
    rng = np.random.default_rng(7)
    G_v = grasp_matrix(_tetrahedron(0.05), np.zeros(3))
    K = closed_loop_stiffness(object_spring_stiffness(K_T, K_R), coupling_stiffness(K_C, 4),
                              G_v)
    M = _spd(rng, 18, 0.003, 0.5)
    design = modal_damping(K, M, xi)
    Phi = design.modes
    np.testing.assert_allclose(Phi.T @ M @ Phi, np.eye(18), atol=1e-9)
    np.testing.assert_allclose(Phi.T @ design.D @ Phi, np.diag(2 * xi * design.omega),
                               atol=1e-6 * design.omega.max())
    # the poles of M ẍ + D ẋ + K x = 0 (independent of the modal algebra)
    n = K.shape[0]
    A = np.block([[np.zeros((n, n)), np.eye(n)],
                  [-np.linalg.solve(M, K), -np.linalg.solve(M, design.D)]])
    poles = np.linalg.eigvals(A)
    if xi < 1.0:
        ratio = -poles.real / np.abs(poles)
        np.testing.assert_allclose(ratio, xi, atol=1e-6)
        np.testing.assert_allclose(np.sort(np.abs(poles)), np.sort(np.repeat(design.omega, 2)),
                                   rtol=1e-6)
    else:  # critical damping: double real poles at −ω
        assert np.all(poles.real < 0.0)
        np.testing.assert_allclose(np.sort(-poles.real), np.sort(np.repeat(design.omega, 2)),
                                   rtol=1e-3)


def test_damping_inputs_inject_the_designed_damping() -> None:
    rng = np.random.default_rng(11)
    G_v = grasp_matrix(_tetrahedron(0.05), np.zeros(3))
    D = _spd(rng, 18, 0.1, 10.0)
    B = damping_inputs_map(G_v, D)
    np.testing.assert_allclose(coupling_map(G_v) @ B, D, atol=1e-10)  # eq. 23


def test_object_velocity_recovers_a_rigid_twist() -> None:
    rng = np.random.default_rng(5)
    points = rng.normal(scale=0.03, size=(3, 3))
    o = points.mean(axis=0)
    twist = rng.normal(size=6)
    pdot = np.concatenate([twist[:3] + np.cross(twist[3:], p - o) for p in points])
    np.testing.assert_allclose(object_velocity(grasp_matrix(points, o), pdot), twist,
                               atol=1e-10)


def test_internal_force_direction_squeezes_without_a_net_wrench() -> None:
    points = np.array([[0.015, 0.0, 0.0], [-0.015, 0.009, 0.0], [-0.015, -0.009, 0.0]])
    normals = np.array([[1.0, 0, 0], [-1.0, 0, 0], [-1.0, 0, 0]])
    e = internal_force_direction(points, -normals, np.zeros(3))
    np.testing.assert_allclose(np.linalg.norm(e), 1.0)
    np.testing.assert_allclose(grasp_matrix(points, np.zeros(3)) @ e, 0.0, atol=1e-12)
    f = e.reshape(3, 3)
    assert np.all(np.sum(f * -normals, axis=1) > 0.0)  # every finger pushes
    np.testing.assert_allclose(f[0], [-2 * f[1, 0], 0, 0], atol=1e-12)  # thumb vs two
