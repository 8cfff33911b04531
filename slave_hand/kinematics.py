"""Hand kinematics from Pinocchio: fingertip and contact-point positions, Jacobians, gravity.

Jacobians are expressed in the palm frame {N_s} (the world of the MJCF is the palm). After
``computeJointJacobians`` Pinocchio holds every joint's motion axis as a world-frame twist
[v_O; ω] (``data.J``, v_O the velocity of the point at the origin of {N_s}), so a point p
rigidly attached to a finger's distal link has the linear Jacobian J_p = J_v − [p]× J_ω over
that finger's joints. The contact Jacobian of the actuated joints accounts for the 1:1 distal
coupling, J_act = J_full C (telemanipulation eq. 4 with q_full = C q_act).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import pinocchio as pin

from mapping.jit import njit, warms
from slave_hand.model import HandModel, coupled_torque_kernel

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@njit(cache=True)
def point_jacobian_kernel(J_world: np.ndarray, first: int, n: int, p: np.ndarray) -> np.ndarray:
    """J_p = J_v − [p]× J_ω (3, n) over the joint columns ``first:first + n`` of data.J."""
    out = np.empty((3, n))
    for m in range(n):
        c = first + m
        wx, wy, wz = J_world[3, c], J_world[4, c], J_world[5, c]
        out[0, m] = J_world[0, c] - (p[1] * wz - p[2] * wy)
        out[1, m] = J_world[1, c] - (p[2] * wx - p[0] * wz)
        out[2, m] = J_world[2, c] - (p[0] * wy - p[1] * wx)
    return out


@njit(cache=True)
def actuated_point_jacobian_kernel(J_world: np.ndarray, first: int, C_finger: np.ndarray,
                                   p: np.ndarray, out: np.ndarray) -> None:
    """J_p(p) C_finger (3, n_act) into ``out``: the point's Jacobian over the joints
    ``first:first + n_full`` of data.J, mapped onto the finger's actuated joints."""
    n_full, n_act = C_finger.shape
    Jp = point_jacobian_kernel(J_world, first, n_full, p)
    for r in range(3):
        for j in range(n_act):
            s = 0.0
            for m in range(n_full):
                s += Jp[r, m] * C_finger[m, j]
            out[r, j] = s


@njit(cache=True)
def contact_jacobian_kernel(
    J_world: np.ndarray, first: np.ndarray, C_finger: np.ndarray, points: np.ndarray
) -> np.ndarray:
    """Block-diagonal J (3 nc, 3 nc): block k = J_p(points[k]) C_finger over finger k's joints
    ``first[k]:first[k] + 4``."""
    nf = points.shape[0]
    n_act = C_finger.shape[1]
    J = np.zeros((3 * nf, n_act * nf))
    for k in range(nf):
        actuated_point_jacobian_kernel(J_world, first[k], C_finger, points[k],
                                       J[3 * k:3 * k + 3, n_act * k:n_act * (k + 1)])
    return J


class HandKinematics:
    """Pinocchio model + data of the hand; call :meth:`update` with q_full before reading."""

    def __init__(self, hand: HandModel) -> None:
        self.hand = hand
        self.model = hand.pin
        self.data = self.model.createData()
        self.C = np.ascontiguousarray(hand.index.C)
        # (4, 3) coupling block of one finger: q_finger_full = C_finger q_finger_act
        self._C_finger = np.ascontiguousarray(hand.index.C[:4, :3])
        # finger -> its first q_full entry (the finger's four joints are contiguous)
        self._first = {f: int(hand.index.full(f)[0]) for f in hand.index.distal_joint}
        self._J_world = self.data.J  # (6, nv) view, refreshed by computeJointJacobians
        self.g = self.data.g  # (nv,) view, refreshed by computeGeneralizedGravity

    def update(self, q_full: np.ndarray) -> None:
        """Forward kinematics, joint Jacobians and frame placements at q_full (20,)."""
        pin.computeJointJacobians(self.model, self.data, q_full)
        pin.updateFramePlacements(self.model, self.data)

    def update_joints(self, q_full: np.ndarray) -> None:
        """Joint placements and Jacobians only (what the contact Jacobians and distal poses
        need; tip frames are not updated)."""
        pin.computeJointJacobians(self.model, self.data, q_full)

    def tip_position(self, finger: str) -> np.ndarray:
        """p_Ns_<finger>_tip (3,), the DH end of the distal link (hemisphere apex)."""
        return self.data.oMf[self.hand.index.tip_frame[finger]].translation.copy()

    def tip_jacobian(self, finger: str) -> np.ndarray:
        """Linear Jacobian (3, 20) of the tip site over the full joint vector."""
        fid = self.hand.index.tip_frame[finger]
        return pin.getFrameJacobian(self.model, self.data, fid, _LWA)[:3]

    def distal_pose(self, finger: str) -> pin.SE3:
        """Ns_T_distal, pose of the distal joint frame in the palm frame."""
        return self.data.oMi[self.hand.index.distal_joint[finger]]

    def point_jacobian(self, finger: str, p_Ns: np.ndarray) -> np.ndarray:
        """Linear Jacobian (3, 20) of a point p_Ns fixed to the finger's distal link."""
        J = np.zeros((3, self.model.nv))
        first = self._first[finger]
        n = self._C_finger.shape[0]
        J[:, first : first + n] = point_jacobian_kernel(
            self._J_world, first, n, np.ascontiguousarray(p_Ns, dtype=float))
        return J

    def contact_jacobian(self, fingers: Sequence[str], points_Ns: np.ndarray) -> np.ndarray:
        """J (3 nc, 3 nc) of the contact points over the fingers' actuated joints, J_full C."""
        return self.contact_jacobian_of(self.first_joints(fingers), points_Ns)

    def contact_jacobian_of(self, first: np.ndarray, points_Ns: np.ndarray) -> np.ndarray:
        """:meth:`contact_jacobian` with the fingers given by their first q_full entries
        (int64 array, see :meth:`first_joints`): the per-cycle call."""
        return contact_jacobian_kernel(self._J_world, first, self._C_finger,
                                       np.ascontiguousarray(points_Ns, dtype=float))

    def contact_jacobian_at(self, fingers: Sequence[str], q_act: np.ndarray,
                            points_Ns: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
        """J(q) of the contact points ``points_Ns`` (nc, 3), given at the actuated joints
        ``q_act`` (15,) and fixed to their fingers' distal links, as a function of the
        fingers' own actuated joints q (3 nc, in :meth:`contact_jacobian` order; the other
        joints stay at q_act): p_k(q) = ⁰T_k(q) ⁰T_k(q_act)⁻¹ p_k, J(q) = J_full(q) C at them.

        Uses its own Pinocchio data, so it never disturbs :meth:`update`'s state; at
        q = q_act it gives :meth:`contact_jacobian` (``mapping.workspace`` walks it).
        """
        data = self.model.createData()
        first = self.first_joints(fingers)
        joints = [self.hand.index.distal_joint[f] for f in fingers]
        cols = np.concatenate([self.hand.index.actuated(f) for f in fingers])
        q_base = np.array(q_act, dtype=float)
        pin.computeJointJacobians(self.model, data, self.C @ q_base)
        local = [data.oMi[j].actInv(np.asarray(p, dtype=float))
                 for j, p in zip(joints, points_Ns, strict=True)]
        C_finger = self._C_finger

        def jacobian(q: np.ndarray) -> np.ndarray:
            q_all = q_base.copy()
            q_all[cols] = q
            pin.computeJointJacobians(self.model, data, self.C @ q_all)
            points = np.array([data.oMi[j].act(p) for j, p in zip(joints, local, strict=True)])
            return contact_jacobian_kernel(data.J, first, C_finger, points)

        return jacobian

    def first_joints(self, fingers: Sequence[str]) -> np.ndarray:
        """First q_full entry of each finger (int64), for :meth:`contact_jacobian_of`."""
        return np.array([self._first[f] for f in fingers], dtype=np.int64)

    def gravity_actuated(self, q_full: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Gravity torques on the actuated joints, Cᵀ g(q) (15,) (gravity of the MJCF, −z);
        written into ``out`` when given."""
        self.gravity(q_full)
        if out is None:
            out = np.empty(self.C.shape[1])
        coupled_torque_kernel(self.C, self.g, out)
        return out

    def gravity(self, q_full: np.ndarray) -> np.ndarray:
        """Refresh and return g(q) of the full joints (20,): a view, valid until the next call."""
        pin.computeGeneralizedGravity(self.model, self.data, q_full)
        return self.g


@warms
def _warm_up() -> None:
    """contact_jacobian_kernel once, on scratch arrays of the types :meth:`HandKinematics.
    contact_jacobian_of` passes (Pinocchio's data.J is column-major)."""
    contact_jacobian_kernel(np.zeros((6, 20), order="F"), np.array([0, 4, 8], dtype=np.int64),
                            np.zeros((4, 3)), np.zeros((3, 3)))
