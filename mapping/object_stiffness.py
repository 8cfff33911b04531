"""Cartesian fingertip stiffness and object stiffness with a minimum grip (R2 paper §II-B, §III).

Pure functions on numpy arrays (no time, no I/O), in the project's sign convention
(mapping/grasp.py): **w = G λ**, λ the forces the fingertips apply to the object, w the net
force and moment they exert about the object centre. The paper's controller is planar
(x, y, φ of an object in a plane parallel to the palm); everything here is its spatial form:

- fingertip stiffness, τ = Jᵀ K_x (x_d − x) (R2 paper eqs. 4–5): :func:`fingertip_torque`;
- joint-limit repelling torques (R2 paper eq. 8, sign of its lower branch fixed, see
  docs/references.md): :func:`joint_limit_torque`;
- object stiffness wrench w = K_obj e (R2 paper eq. 9) with the 6-D pose error
  e = [o_d − o; θ], θ the rotation vector of R_d Rᵀ: :func:`pose_error`;
- internal forces whose lines of action pass through the object centre (R2 paper eqs. 11–12:
  the constraint rows [r_i ×] f_i = 0 next to G): :func:`centre_internal_forces`;
- the fingertip forces f_c = G⁺ w + n λ with the smallest λ that keeps every fingertip's
  normal force at or above f_grip,min (R2 paper eq. 13): :func:`grip_distribution`;
- fingertip set points x_d = x + K_x⁻¹ f (R2 paper eq. 14), never past the object centre
  (R2 paper §III): :func:`fingertip_setpoints`;
- the object pose from the fingertips, a rigid fit of the contact points taken at the start
  of the grasp (the paper's virtual object position, in 3-D): :func:`fit_object_pose`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from mapping.grasp import grasp_matrix
from mapping.linalg import DEFAULT_RTOL, null_space, pinv
from mapping.pose import quat_wxyz, rotation_of

#: Below this distance of the object centre from a fingertip the centre direction is
#: undefined (m).
_CENTRE_MIN_DISTANCE = 1e-6


def fingertip_torque(J: np.ndarray, K_x: np.ndarray, x_d: np.ndarray, x: np.ndarray) -> np.ndarray:
    """τ_d = J(q)ᵀ f_x,d with f_x,d = K_x (x_d − x) (R2 paper eqs. 4–5).

    J (3, n) is the fingertip's linear Jacobian over its joints, K_x (3, 3) its Cartesian
    stiffness, x_d and x (3,) the set point and the fingertip position.
    """
    return np.asarray(J, dtype=float).T @ (np.asarray(K_x, dtype=float) @ (
        np.asarray(x_d, dtype=float) - np.asarray(x, dtype=float)))


def joint_limit_torque(q: np.ndarray, q_min: np.ndarray, q_max: np.ndarray,
                       k: np.ndarray | float, delta: np.ndarray | float) -> np.ndarray:
    """Repelling torques of R2 paper eq. 8, per joint i:

    τ_lim,i = −k_i (q_i − (q_max,i − δ_i))  for q_i > q_max,i − δ_i,
    τ_lim,i = −k_i (q_i − (q_min,i + δ_i))  for q_i < q_min,i + δ_i,
    τ_lim,i = 0 otherwise.

    The torque grows linearly with the depth into the safe zone δ_i and always points away
    from the nearer limit (the printed lower branch has the opposite sign, which would pull a
    joint onto its stop: docs/references.md).
    """
    q = np.asarray(q, dtype=float)
    lo = np.asarray(q_min, dtype=float) + delta
    hi = np.asarray(q_max, dtype=float) - delta
    return -np.asarray(k, dtype=float) * (q - np.clip(q, lo, np.maximum(lo, hi)))


def pose_error(palm_T_goal: np.ndarray, palm_T_object: np.ndarray) -> np.ndarray:
    """e = [o_d − o; θ] (6,): θ the rotation vector of R_d Rᵀ in {N_s} (poses [x y z qw qx qy
    qz]); the spatial form of R2 paper eq. 9's error [x_od − x_o, y_od − y_o, φ_d − φ]."""
    goal, obj = np.asarray(palm_T_goal, dtype=float), np.asarray(palm_T_object, dtype=float)
    return np.concatenate([goal[:3] - obj[:3],
                           pin.log3(rotation_of(goal) @ rotation_of(obj).T)])


def object_stiffness_matrix(k_translation: float, k_rotation: float) -> np.ndarray:
    """K_obj = diag(k_t, k_t, k_t, k_r, k_r, k_r) (6, 6), R2 paper eq. 9's diagonal stiffness."""
    return np.diag([k_translation] * 3 + [k_rotation] * 3).astype(float)


def contact_plane_centre(points: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """The object centre moved into the span of the contact points: onto their plane for three
    contacts, onto their line for two, unchanged for four or more.

    Lines of action through a common point that sum to zero force need that point in the
    contacts' plane (three contacts) or on their line (two): R2 paper eqs. 11–12 then have one
    solution. The move is the contacts' offset from a face-centred grasp (sub-millimetre here).
    """
    p = np.asarray(points, dtype=float)
    o = np.asarray(centre, dtype=float)
    if p.shape[0] == 2:
        u = p[1] - p[0]
        return p[0] + u * (u @ (o - p[0])) / (u @ u)
    if p.shape[0] == 3:
        n = np.cross(p[1] - p[0], p[2] - p[0])
        n /= np.linalg.norm(n)
        return o - n * (n @ (o - p[0]))
    return o


def centre_internal_forces(points: np.ndarray, centre: np.ndarray,
                           rtol: float = DEFAULT_RTOL) -> np.ndarray:
    """n (3 nf,): internal fingertip forces whose lines of action pass through ``centre``
    (R2 paper eqs. 11–12), unit norm, squeezing (every f_i points from p_i towards the centre).

    n spans N([G; C_1; …; C_nf]) with C_i f = [r_i ×] f_i (the spatial form of the printed
    constraint row (y_i − y_o) f_x − (x_i − x_o) f_y = 0): zero net force and moment, and each
    f_i parallel to r_i = p_i − o. With two or three contacts ``centre`` must lie in their span
    (:func:`contact_plane_centre`); with four or more, where that null space has more than one
    direction, n is the projection onto it of the equal squeeze f_i ∝ (o − p_i). Raises
    ``ValueError`` when no squeezing solution exists.
    """
    p = np.asarray(points, dtype=float)
    o = np.asarray(centre, dtype=float)
    nf = p.shape[0]
    if nf < 2:
        raise ValueError("internal forces need at least two contacts")
    r = p - o
    dist = np.linalg.norm(r, axis=1)
    if (dist < _CENTRE_MIN_DISTANCE).any():
        raise ValueError("a contact point lies at the object centre")
    C = np.zeros((3 * nf, 3 * nf))
    for i in range(nf):
        rx, ry, rz = r[i]
        C[3 * i : 3 * i + 3, 3 * i : 3 * i + 3] = [[0.0, -rz, ry], [rz, 0.0, -rx], [-ry, rx, 0.0]]
    N = null_space(np.vstack([grasp_matrix(p, o), C]), rtol)
    if N.shape[1] == 0:
        raise ValueError("no internal force passes through the object centre (is the centre "
                         "in the contacts' plane?)")
    squeeze = (-r / dist[:, None]).reshape(-1)
    n = N[:, 0] if N.shape[1] == 1 else N @ (N.T @ squeeze)
    if n @ squeeze < 0.0:
        n = -n
    along = np.einsum("ij,ij->i", n.reshape(nf, 3), -r / dist[:, None])
    if (along <= 0.0).any():
        raise ValueError("the internal force through the object centre would pull a fingertip")
    return n / np.linalg.norm(n)


class GripDistribution(NamedTuple):
    """Fingertip forces of R2 paper eq. 13, f_c = G⁺ w + n λ."""

    forces: np.ndarray  # (nf, 3) forces the fingertips apply to the object, {N_s}
    lam: float  # λ used: the norm of the internal force n λ, N
    lam_min: float  # smallest λ that keeps every normal force ≥ f_grip,min, N
    normal_forces: np.ndarray  # (nf,) ν_iᵀ f_i, the normal (squeezing) force of each fingertip
    internal: np.ndarray  # (nf, 3) the unit internal force n, per fingertip


def grip_distribution(G: np.ndarray, w: np.ndarray, n: np.ndarray, normals_in: np.ndarray,
                      grip: float, f_min: float, rtol: float = DEFAULT_RTOL,
                      ) -> GripDistribution:
    """f_c = G⁺ w + n λ, λ = max(√nf grip, λ_min) (R2 paper eq. 13).

    G (6, 3 nf) is the grasp matrix about the object centre, w (6,) the wanted object wrench
    (R2 paper eq. 9), n (3 nf,) the unit internal force (:func:`centre_internal_forces`),
    ``normals_in`` (nf, 3) the inward unit normals ν_i of the object surface at the contacts.
    ``grip`` is the wanted internal force as an RMS per fingertip (‖n λ‖ = √nf grip, the
    project's grip, slave_hand/torque_control.py). λ_min = max_i (f_min − ν_iᵀ (G⁺ w)_i) /
    ν_iᵀ n_i is the paper's condition that the smallest normal force is at least
    f_grip,min = ``f_min``. Raises ``ValueError`` when n does not press on every fingertip.
    """
    nu = np.asarray(normals_in, dtype=float)
    nf = nu.shape[0]
    n3 = np.asarray(n, dtype=float).reshape(nf, 3)
    n_normal = np.einsum("ij,ij->i", n3, nu)
    if (n_normal <= 0.0).any():
        raise ValueError("the internal forces do not press every fingertip onto the object")
    f_w = (pinv(np.asarray(G, dtype=float), rtol) @ np.asarray(w, dtype=float)).reshape(nf, 3)
    w_normal = np.einsum("ij,ij->i", f_w, nu)
    lam_min = float(np.max((f_min - w_normal) / n_normal))
    lam = max(float(np.sqrt(nf) * grip), lam_min)
    return GripDistribution(f_w + lam * n3, lam, lam_min, w_normal + lam * n_normal, n3)


def fingertip_setpoints(x: np.ndarray, forces: np.ndarray, K_x: np.ndarray,
                        centre: np.ndarray) -> np.ndarray:
    """x_d,i = x_i + K_x⁻¹ f_i (R2 paper eq. 14), (nf, 3), with the component of x_d,i − x_i
    towards the object centre capped at the fingertip's distance from it, so that a slipping or
    dropped object lets the fingers come together and stop (R2 paper §III)."""
    x = np.asarray(x, dtype=float)
    step = np.linalg.solve(np.asarray(K_x, dtype=float), np.asarray(forces, dtype=float).T).T
    to_centre = np.asarray(centre, dtype=float) - x
    dist = np.linalg.norm(to_centre, axis=1)
    u = to_centre / np.maximum(dist, _CENTRE_MIN_DISTANCE)[:, None]
    excess = np.maximum(np.einsum("ij,ij->i", step, u) - dist, 0.0)
    return x + step - excess[:, None] * u


def fit_object_pose(points_B: np.ndarray, points_Ns: np.ndarray) -> np.ndarray:
    """palm_T_object [x y z qw qx qy qz] that best maps the contact points ``points_B`` (object
    frame, taken at the start of the grasp) onto the fingertips ``points_Ns`` now (least
    squares, Kabsch): the fingertips' virtual object (R2 paper §III, "the object position is
    the centroid of the fingertip positions") with the orientation the three points fix.
    Needs three or more non-collinear points."""
    a = np.asarray(points_B, dtype=float)
    b = np.asarray(points_Ns, dtype=float)
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    U, _, Vt = np.linalg.svd((a - ca).T @ (b - cb))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return np.concatenate([cb - R @ ca, quat_wxyz(R)])
