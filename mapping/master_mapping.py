"""Master-side object mapping for two fingertips (telemanipulation §III-A, §III-B).

Sign convention (mapping/grasp.py): w = G λ, λ the forces the fingers apply to the object.
The slave reports w_s = G_s λ_s, the wrench its fingers apply to the cube. The master gives
the operator's fingers the forces their own fingers would feel holding that object: they
would apply λ_m = G_m# w_s + N_Gm ξ to it (telemanipulation eq. 12, master side) and feel
the reaction, so the force rendered on finger i is f_i = −s λ_m,i (s the force scaling).
A cube held against gravity (w_s = +m g ẑ) thus feels heavy (f_i = −m g ẑ / 2), and the
internal-force term, with ξ ≥ 0 along the squeeze direction n = [e; −e]/√2 (e = (p2 − p1)/d_m,
thumb pushing toward the index), renders as the fingers being pushed apart: a squeeze is
resisted. ‖N_Gm ξ‖ = ξ is the slave's internal-force estimate ‖(I − G_s# G_s) λ_s‖.

Compiled kernels (numba) for the 1–4 kHz master loop; finger forces are (2, 3) arrays,
row 0 the thumb (p1), row 1 the index (p2), N, {N_m}.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from mapping.jit import njit


class MasterGrasp(NamedTuple):
    """Pseudo-inverse and squeeze direction of G_m (w = G_m λ) for two points about o_m."""

    o_m: np.ndarray  # (3,) midpoint, the reference point of the wrenches
    G_pinv: np.ndarray  # (6, 6), G_m#
    n_squeeze: np.ndarray  # (6,) unit basis of N(G_m), thumb pushing toward the index


@njit(cache=True)
def master_grasp(p1: np.ndarray, p2: np.ndarray) -> MasterGrasp:
    """G_m about the midpoint o_m of p1, p2, its pseudo-inverse G_m# and N(G_m) (§III-B).

    With r = (p2 − p1)/2 the two-contact pseudo-inverse is closed-form,
    λ_1 = f/2 + [r×] m / (2‖r‖²), λ_2 = f/2 − [r×] m / (2‖r‖²) (the moment about p2 − p1 is
    not renderable and drops out), and N(G_m) is spanned by [e; −e]/√2, e = r/‖r‖. The test
    suite checks both against the SVD of :func:`mapping.grasp.grasp_matrix`.
    """
    if p1.shape[0] != 3 or p2.shape[0] != 3:
        raise ValueError("master grasp needs two 3-vectors")
    rx, ry, rz = 0.5 * (p2[0] - p1[0]), 0.5 * (p2[1] - p1[1]), 0.5 * (p2[2] - p1[2])
    r2 = rx * rx + ry * ry + rz * rz
    if not (r2 > 0.0 and math.isfinite(r2)):
        raise ValueError("master grasp needs two distinct finite points")
    x, y, z = (0.5 / r2) * rx, (0.5 / r2) * ry, (0.5 / r2) * rz  # [r×] / (2‖r‖²)
    G_pinv = np.zeros((6, 6))
    for i in range(3):
        G_pinv[i, i] = 0.5
        G_pinv[3 + i, i] = 0.5
    G_pinv[0, 4], G_pinv[0, 5] = -z, y
    G_pinv[1, 3], G_pinv[1, 5] = z, -x
    G_pinv[2, 3], G_pinv[2, 4] = -y, x
    G_pinv[3, 4], G_pinv[3, 5] = z, -y
    G_pinv[4, 3], G_pinv[4, 5] = -z, x
    G_pinv[5, 3], G_pinv[5, 4] = y, -x
    k = 1.0 / math.sqrt(2.0 * r2)
    n = np.empty(6)
    n[0], n[1], n[2], n[3], n[4], n[5] = k * rx, k * ry, k * rz, -k * rx, -k * ry, -k * rz
    o_m = np.empty(3)
    for j in range(3):
        o_m[j] = 0.5 * (p1[j] + p2[j])
    return MasterGrasp(o_m, G_pinv, n)


@njit(cache=True)
def object_increment(mg: MasterGrasp, dp_m: np.ndarray) -> np.ndarray:
    """Δu_m = (G_mᵀ)# Δp_m = (G_m#)ᵀ Δp_m, Δp_m = [Δp1; Δp2] (telemanipulation §III-A).

    The minimum-norm solution: no rotation about p2 − p1 (not observable with 3-DOF devices).
    Applied to the stacked fingertip velocities it gives the virtual-object twist.
    """
    du = np.zeros(6)
    for j in range(6):
        for i in range(6):
            du[j] += mg.G_pinv[i, j] * dp_m[i]
    return du


@njit(cache=True)
def master_contact_forces(mg: MasterGrasp, w: np.ndarray, xi: float) -> np.ndarray:
    """λ_m = G_m# w + N_Gm ξ (telemanipulation §III-B) with ‖N_Gm ξ‖ = ξ ≥ 0 (a squeeze)."""
    if not math.isfinite(xi) or xi < 0.0:
        raise ValueError("internal force xi must be finite and >= 0")
    lam = np.zeros(6)
    for i in range(6):
        for j in range(6):
            lam[i] += mg.G_pinv[i, j] * w[j]
        lam[i] += xi * mg.n_squeeze[i]
    return lam


@njit(cache=True)
def rendered_forces(mg: MasterGrasp, w_s: np.ndarray, xi: float, scale: float,
                    max_force_n: float, w_env: np.ndarray | None = None) -> np.ndarray:
    """f_i = −s λ_m,i + (G_m# w_env)_i, then both limited together to ‖f_i‖ ≤ max_force_n.

    λ_m from :func:`master_contact_forces` (w_s and ξ from the slave); w_env is a wrench the
    master's own environment (the virtual walls) applies to the virtual object, unscaled.
    Scaling the two fingers together keeps the ratio of object wrench to squeeze. Returns the
    (2, 3) finger forces.
    """
    w = np.empty(6)
    for j in range(6):
        w[j] = -scale * w_s[j]
        if w_env is not None:
            w[j] += w_env[j]
    f = master_contact_forces(mg, w, 0.0)
    for i in range(6):
        f[i] -= (scale * xi) * mg.n_squeeze[i]
    f2 = f.reshape((2, 3))
    limit_forces(f2, max_force_n, f2)
    return f2


@njit(cache=True)
def limit_forces(f: np.ndarray, max_force_n: float, out: np.ndarray) -> None:
    """out = rows of f (one per finger) scaled by one common factor so no row exceeds
    max_force_n (out may be f)."""
    peak = 0.0
    for i in range(f.shape[0]):
        peak = max(peak, math.sqrt(f[i, 0] * f[i, 0] + f[i, 1] * f[i, 1] + f[i, 2] * f[i, 2]))
    s = max_force_n / peak if peak > max_force_n else 1.0
    for i in range(f.shape[0]):
        for j in range(f.shape[1]):
            out[i, j] = s * f[i, j]


@njit(cache=True)
def rotate_wrench(R_a_b: np.ndarray, w_b: np.ndarray, w_a: np.ndarray) -> None:
    """w_a = a wrench [f; m] expressed in frame b, re-expressed in frame a (same reference
    point)."""
    for i in range(3):
        f = m = 0.0
        for j in range(3):
            f += R_a_b[i, j] * w_b[j]
            m += R_a_b[i, j] * w_b[3 + j]
        w_a[i], w_a[3 + i] = f, m
