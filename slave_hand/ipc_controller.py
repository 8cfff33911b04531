"""The Intrinsically Passive Controller on the DLR-HIT Hand II (IPC paper eqs. 7–15, 22–25).

A :class:`slave_hand.torque_control.TorqueController`. A virtual object (mass m_v, inertia
i_v I₃, pose x_v in {N_s}) is simulated at the physics rate (IPC paper eq. 7). The object
spring K_o = blockdiag(K_t, K_r) ties it to the desired pose x_v,d (IPC paper eq. 11); a
coupling spring k_c I₃ ties each virtual contact point p_c,i (fixed in the virtual object) to
its fingertip's contact point p_f,i (fixed in the distal link; IPC paper eq. 12). The
fingertips get f_f = K_c (p_c − p_f) + f_cd, the virtual object −f_c at the p_c plus the
object spring (eqs. 8–13), the joints τ = Jᵀ f_f + Cᵀ g (eq. 15).

The grip: at the start the virtual contact points sit 1/k_c · y inside the fingertips, y the
internal force of the held grasp (the inward normals projected on the null space of G_r,
scaled to an RMS of ``grip_n`` per fingertip), so the coupling springs squeeze with y and the
virtual object is at equilibrium where the real one is: nothing moves. A new grip scales y.

Once per mapping cycle (:meth:`IpcController.set_goal`) the controller refreshes the contact
Jacobian J and the fingertip points from Pinocchio, G_v, G_r and the object's weight share;
every ``design_period_s`` (and at the start) the damping design (eqs. 22–24:
double diagonalization of (K, M), M = blockdiag(m_v I₃, i_v I₃, Λ_f + P ᵀ M_o P) with Λ_f the
fingertips' Cartesian inertia and P = (G_rᵀ)⁺ the object's share, eq. 25) and the designed
K_eff (eq. 20). At the physics rate (:meth:`IpcController.torque_into`) the fingertip points
are the cycle's plus J Δq, their velocities J q̇.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from mapping.grasp import grasp_matrix
from mapping.ipc import (
    closed_loop_stiffness,
    coupling_stiffness,
    damping_inputs_map,
    effective_stiffness,
    internal_force_direction,
    modal_damping,
    object_spring_stiffness,
)
from mapping.ipc_kernels import ipc_step_kernel
from mapping.pose import quat_wxyz
from slave_hand.contacts import ContactReader
from slave_hand.ipc_config import IpcConfig
from slave_hand.torque_control import HeldGrasp, ObjectGoal

if TYPE_CHECKING:
    from slave_hand.config import SlaveConfig
    from slave_hand.hand import SlaveHand

GRAVITY_NS = np.array([0.0, 0.0, -9.81])  # gravity in {N_s} (the MJCF's −z)


def _quat_to_matrix(q: np.ndarray) -> np.ndarray:
    R = np.empty((3, 3))
    w, x, y, z = q
    R[:] = [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]
    return R


class IpcController:
    """IPC of a held grasp (module doc)."""

    name = "ipc"

    def __init__(self, config: IpcConfig, dt: float, object_mass: float,
                 object_inertia: float, mapping_rate_hz: float = 200.0) -> None:
        self.config = config
        self.dt = float(dt)
        self.K_o = object_spring_stiffness(config.k_t, config.k_r)
        self._k_c = float(config.k_c)
        self._m_v, self._i_v = float(config.m_v), float(config.i_v)
        self._m_o, self._i_o = float(object_mass), float(object_inertia)
        self._weight = self._m_o * -GRAVITY_NS if config.object_weight else np.zeros(3)
        self._gains = np.array([config.k_c, config.k_t, config.k_r, config.m_v, config.i_v,
                                self.dt])
        self._M_o = np.array([self._m_o] * 3 + [self._i_o] * 3)
        # the damping design every design_period_s (the grasp changes slowly), ≥ 1 cycle
        self._design_every = max(1, round(config.design_period_s * mapping_rate_hz))
        self.started = False
        self._hand: SlaveHand | None = None

    @classmethod
    def of(cls, config: SlaveConfig) -> IpcController:
        """The IPC of ``config.ipc`` at the physics rate, for ``config.object``."""
        obj = config.object
        inertia = (obj.mass * obj.size**2 / 6.0 if obj.shape == "box"
                   else 0.1 * obj.mass * obj.size**2)  # cube m s²/6; sphere 2/5 m (s/2)²
        return cls(config.ipc, 1.0 / config.physics_rate_hz, obj.mass, inertia,
                   config.mapping_rate_hz)

    # --- start --------------------------------------------------------------------------

    def start(self, hand: SlaveHand, grasp: HeldGrasp) -> None:
        kin, index = hand.kin, hand.hand.index
        self.fingers = grasp.fingers
        nf = len(grasp.fingers)
        self._nf = nf
        self.cols = np.concatenate([index.actuated(f) for f in grasp.fingers])
        self._act_cols = index.act_joints[self.cols]
        others = np.setdiff1d(np.arange(index.C.shape[1]), self.cols)
        self._others, self._act_others = others, index.act_joints[others]
        self._first = kin.first_joints(grasp.fingers)
        self._joints = [index.distal_joint[f] for f in grasp.fingers]
        self.K_c = coupling_stiffness(self._k_c, nf)
        self._reader = ContactReader(hand.m, index, grasp.fingers)
        kin.update_joints(hand.q_full)
        points = np.asarray(grasp.points_Ns, dtype=float)
        self._local = [kin.data.oMi[j].actInv(p) for j, p in zip(self._joints, points,
                                                                   strict=True)]
        pose = np.asarray(grasp.palm_T_object, dtype=float)
        self.p_v, self.R_v = pose[:3].copy(), _quat_to_matrix(pose[3:])
        self.v_v, self.w_v = np.zeros(3), np.zeros(3)
        self.o_r, self.R_r = self.p_v.copy(), self.R_v.copy()  # eq. 25 estimate
        self.p_start, self.R_start = self.p_v.copy(), self.R_v.copy()
        inward = (-np.asarray(grasp.normals_Ns, dtype=float) if grasp.normals_Ns is not None
                  else self.p_v - points)
        e = internal_force_direction(points, inward, self.p_v)
        self.e = e
        # r_i(g) = a_i + b_i g in the virtual object's frame (rest lengths: module doc)
        self._a = (points - self.p_v) @ self.R_v
        self._b = (np.sqrt(nf) / self._k_c) * e.reshape(nf, 3) @ self.R_v
        self.grip_n = float(grasp.grip_n)
        self.p_d, self.R_d = self.p_v.copy(), self.R_v.copy()
        self._r = self._a + self._b * self.grip_n
        self.hand_tau_max = hand.hand.tau_max
        self._armature = hand.m.dof_armature[: index.nq_hand].copy()  # the drives' inertia
        self.kq, self.dq = hand.controller.kq, hand.controller.dq
        n = 3 * nf
        self._xdot = np.zeros(6 + n)
        self._f_ff = np.zeros(n)
        self._cycles = self._design_every  # design at the start
        self._refresh(hand)
        self.started = True

    # --- the object level ---------------------------------------------------------------

    def set_goal(self, goal: ObjectGoal) -> None:
        pose = np.asarray(goal.palm_T_object, dtype=float)
        self.p_d = pose[:3].copy()
        self.R_d = _quat_to_matrix(pose[3:])
        self.grip_n = float(goal.grip_n)
        self._r = self._a + self._b * self.grip_n
        if self._hand is not None:
            self._refresh(self._hand)

    def _refresh(self, hand: SlaveHand) -> None:
        """The per-cycle quantities at the current state (module doc)."""
        self._hand = hand
        kin = hand.kin
        kin.update_joints(hand.q_full)
        data = kin.data
        if self.config.track_contacts:  # the spring ends follow the contacts rolling on the tips
            reader = self._reader
            reader.read(hand.d)
            for k, j in enumerate(self._joints):
                if reader.touching[k]:
                    self._local[k] = data.oMi[j].actInv(reader.point[k].copy())
        self.p_f0 = np.array([data.oMi[j].act(p) for j, p in zip(self._joints, self._local,
                                                                   strict=True)])
        self.q0 = hand.d.qpos[self._act_cols].copy()
        self.J = np.ascontiguousarray(kin.contact_jacobian_of(self._first, self.p_f0))
        for R in (self.R_v, self.R_r):  # keep the integrated rotations orthonormal (polar
            R[:] = R @ (1.5 * np.eye(3) - 0.5 * R.T @ R)  # decomposition, one Newton step)
        p_c = self.p_v + self._r @ self.R_v.T
        self.G_v = grasp_matrix(p_c, self.p_v, check_finite=False)
        G_r = self.G_r = grasp_matrix(self.p_f0, self.o_r, check_finite=False)
        pinv_G_r = G_r.T @ np.linalg.inv(G_r @ G_r.T)  # full row rank (a grasp)
        self.P = np.ascontiguousarray(pinv_G_r.T)  # eq. 25: ẋ_r = (G_rᵀ)⁺ ṗ_f
        self._f_ff = np.ascontiguousarray(pinv_G_r[:, :3] @ self._weight)
        self._cycles += 1
        if self._cycles >= self._design_every:
            self._cycles = 0
            self._design(hand)

    def _design(self, hand: SlaveHand) -> None:
        """The damping design (eqs. 22–24) and K_eff (eq. 20) at the current grasp."""
        kin = hand.kin
        # fingertip Cartesian inertia of the grasping fingers, Λ_f = (J M⁻¹ Jᵀ)⁻¹, with the
        # drives' armature (Pinocchio's crba holds the links only)
        M_full = pin.crba(kin.model, kin.data, hand.q_full)
        M_full = np.triu(M_full) + np.triu(M_full, 1).T
        C = kin.C
        n_hand = C.shape[0]
        M_hand = M_full[:n_hand, :n_hand] + np.diag(self._armature)
        M_act = (C.T @ M_hand @ C)[np.ix_(self.cols, self.cols)]
        Lam = np.linalg.inv(self.J @ np.linalg.solve(M_act, self.J.T))
        n = 3 * self._nf
        M = np.zeros((6 + n, 6 + n))
        M[:3, :3] = self._m_v * np.eye(3)
        M[3:6, 3:6] = self._i_v * np.eye(3)
        M[6:, 6:] = 0.5 * (Lam + Lam.T) + (self.P.T * self._M_o) @ self.P
        K = closed_loop_stiffness(self.K_o, self.K_c, self.G_v)
        self.design = modal_damping(K, M, self.config.xi)
        self.B = np.ascontiguousarray(damping_inputs_map(self.G_v, self.design.D))
        self.K_eff = effective_stiffness(self.K_o, self.K_c, self.G_v, self.G_r)

    def stiffness(self) -> np.ndarray:
        return self.K_eff

    def grip_compliance(self) -> float:
        """n / k_c: the grip g puts g √n along the unit internal-force direction, spread over
        the n coupling springs k_c (energy ½ n g² / k_c)."""
        return self.K_c.shape[0] / 3 / self._k_c

    # --- the low level --------------------------------------------------------------------

    def torque_into(self, hand: SlaveHand, out: np.ndarray) -> None:
        """One physics period: ``mapping.ipc_kernels.ipc_step_kernel`` (eqs. 7–15, 25)."""
        ipc_step_kernel(hand.d.qpos, hand.d.qvel, self._act_cols, self.q0, self.p_f0, self.J,
                        self._r, self.p_v, self.v_v, self.w_v, self.R_v, self.o_r, self.R_r,
                        self.p_d, self.R_d, self.B, self.P, self._f_ff, self._gains,
                        hand.tau_gravity, self.cols, self._others, self._act_others, self.kq,
                        self.dq, hand.q_ref, self.hand_tau_max, out)

    # --- telemetry ------------------------------------------------------------------------

    def virtual_pose(self) -> np.ndarray:
        """[x y z qw qx qy qz] (7,) of the virtual object in {N_s}."""
        return np.concatenate([self.p_v, quat_wxyz(self.R_v)])
