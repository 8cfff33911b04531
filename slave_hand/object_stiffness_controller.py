"""Object stiffness control with a minimum grip on the DLR-HIT Hand II (R2 paper §II-B, §III).

A :class:`~slave_hand.torque_control.TorqueController` with the R2 paper's two-rate hierarchy:

- **object level** (:meth:`ObjectStiffnessController.set_goal`, once per slave mapping cycle;
  the paper's 50 Hz GUI computer): the object pose is estimated from the fingertips (a rigid
  fit of the contact points taken at the start, :func:`mapping.object_stiffness.fit_object_pose`),
  the object stiffness wrench w = K_obj e (R2 paper eq. 9, plus the object's weight when
  ``compensate_weight``) is distributed over the fingertips with internal forces through the
  object centre and the smallest λ that keeps every normal force ≥ f_grip,min (R2 paper eqs.
  11–13), and each fingertip gets the set point x_d = x + K_x⁻¹ f (R2 paper eq. 14);
- **low level** (:meth:`ObjectStiffnessController.torque_into`, once per physics period; the
  paper's 500 Hz finger loop): fingertip Cartesian stiffness towards x_d with Cartesian
  damping, τ = Jᵀ (K_x (x_d − x) − D_x ẋ) (R2 paper eqs. 4–5), plus the joint-limit repelling
  torques (R2 paper eq. 8), plus the gravity torques Cᵀ g(q) of the hand's Pinocchio model
  (``hand.tau_gravity``, refreshed by the hand before each step), saturated at τ_max.
  Fingers that do not grasp are held at their start joints.

The DLR-HIT Hand II finger has three actuated joints for the three fingertip coordinates (the
distal joint is coupled 1:1 to the medial one), so eq. 5 applies as it stands: the paper's
thumb distal stiffness (eq. 6) and yaw-joint stiffness near the primary fingers' singularity
(eq. 7) answer the R2 fingers' kinematics and are not needed. The fingertip x is the contact
point at the start, fixed to the distal link (the pad's rolling is neglected).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin

from mapping.grasp import grasp_matrix
from mapping.jit import njit, warms
from mapping.object_stiffness import (
    GripDistribution,
    centre_internal_forces,
    contact_plane_centre,
    fingertip_setpoints,
    fit_object_pose,
    grip_distribution,
    object_stiffness_matrix,
    pose_error,
)
from mapping.pose import rotation_of
from slave_hand.config import FINGERS, SlaveConfig
from slave_hand.contacts import ContactReader
from slave_hand.hand import SlaveHand
from slave_hand.kinematics import actuated_point_jacobian_kernel
from slave_hand.model import OBJECT_BODY
from slave_hand.torque_control import HeldGrasp, ObjectGoal


@njit(cache=True)
def fingertip_kernel(J_world: np.ndarray, first: np.ndarray, C_finger: np.ndarray,
                     distal_T: np.ndarray, p_local: np.ndarray, x: np.ndarray,
                     J_act: np.ndarray) -> None:
    """Fingertips x_k = ⁰T_k p_local,k (nf, 3) and their Jacobians over the finger's actuated
    joints J_k = J_p(x_k) C_finger (nf, 3, 3) into ``x`` and ``J_act``."""
    for k in range(x.shape[0]):
        for r in range(3):
            s = distal_T[k, r, 3]
            for c in range(3):
                s += distal_T[k, r, c] * p_local[k, c]
            x[k, r] = s
        actuated_point_jacobian_kernel(J_world, first[k], C_finger, x[k], J_act[k])


@njit(cache=True)
def low_level_kernel(
    x: np.ndarray, J_act: np.ndarray, x_d: np.ndarray, finger_cols: np.ndarray,
    k_x: float, d_x: float, qpos: np.ndarray, qvel: np.ndarray, act: np.ndarray,
    idle: np.ndarray, q_hold: np.ndarray, idle_kq: float, idle_dq: float,
    q_min: np.ndarray, q_max: np.ndarray, k_lim: float, delta: float,
    tau_max: np.ndarray, tau_gravity: np.ndarray, tau_limit: np.ndarray, out: np.ndarray,
) -> None:
    """out = sat(Jᵀ (k_x (x_d − x) − d_x J q̇) + τ_lim + τ_g) for the grasping fingers and
    sat(k_q (q_hold − q) − d_q q̇ + τ_lim + τ_g) for the idle ones (R2 paper eqs. 5, 8), with
    the gravity torques τ_g = Cᵀ g(q); the repelling torques into ``tau_limit``."""
    for j in range(out.size):
        q = qpos[act[j]]
        lo, hi = q_min[j] + delta, q_max[j] - delta
        t = 0.0
        if q > hi:
            t = -k_lim * (q - hi)
        elif q < lo:
            t = -k_lim * (q - lo)
        tau_limit[j] = t
        out[j] = tau_gravity[j] + t
        if idle[j]:
            out[j] += idle_kq * (q_hold[j] - q) - idle_dq * qvel[act[j]]
    for k in range(x.shape[0]):
        f = np.empty(3)
        for r in range(3):
            v = 0.0
            for j in range(3):
                v += J_act[k, r, j] * qvel[act[finger_cols[k, j]]]
            f[r] = k_x * (x_d[k, r] - x[k, r]) - d_x * v
        for j in range(3):
            s = 0.0
            for r in range(3):
                s += J_act[k, r, j] * f[r]
            out[finger_cols[k, j]] += s
    for j in range(out.size):
        out[j] = min(max(out[j], -tau_max[j]), tau_max[j])


class ObjectStiffnessController:
    """The R2 paper's object stiffness controller with a minimum grip (module doc)."""

    name = "object_stiffness"

    def __init__(self, config: SlaveConfig) -> None:
        self.config = cfg = config.object_stiffness
        cfg.validate()
        self.K_obj = object_stiffness_matrix(cfg.k_translation, cfg.k_rotation)
        self.K_x = cfg.k_fingertip * np.eye(3)
        self._f_floor = cfg.f_grip_min + cfg.grip_margin  # designed normal-force floor
        #: physics steps after which the low level runs the object level itself when no
        #: goal came (one slave mapping cycle)
        self.period_steps = config.mapping_decimation
        self.goal: ObjectGoal | None = None
        self.last: GripDistribution | None = None
        self.palm_T_estimate = np.zeros(7)

    # --- start: take over the held grasp ----------------------------------------------

    def start(self, hand: SlaveHand, grasp: HeldGrasp) -> None:
        """Record the contact points on the distal links and in the object frame, the inward
        contact normals (MuJoCo's, in the object frame) and the idle fingers' joints; the goal
        is the start pose and grip."""
        index = hand.hand.index
        self.fingers = fingers = tuple(grasp.fingers)
        nf = len(fingers)
        if nf < 3:
            raise ValueError("object_stiffness needs three or more grasping fingers (the "
                             "object pose is fitted to the fingertips)")
        self._model = hand.kin.model
        self._data = self._model.createData()  # own data: the hand's kin is not disturbed
        self._C_finger = np.ascontiguousarray(index.C[:4, :3])
        self._first = np.array([int(index.full(f)[0]) for f in fingers], dtype=np.int64)
        self._distal = [index.distal_joint[f] for f in fingers]
        self._finger_cols = np.array([index.actuated(f) for f in fingers], dtype=np.int64)
        self._act = np.ascontiguousarray(index.act_joints, dtype=np.int64)
        self._idle = np.ones(self._act.size, dtype=np.bool_)
        self._idle[self._finger_cols.reshape(-1)] = False
        self._q_hold = hand.q_act.copy()
        self._q_min, self._q_max = hand.hand.q_min.copy(), hand.hand.q_max.copy()
        self._tau_max = np.ascontiguousarray(hand.hand.tau_max, dtype=float)
        self._nq = index.nq_hand
        self._distal_T = np.zeros((nf, 4, 4))
        self.x = np.zeros((nf, 3))
        self.J_act = np.zeros((nf, 3, 3))
        self.x_d = np.zeros((nf, 3))
        self.tau_limit = np.zeros(self._act.size)
        self._p_local = np.zeros((nf, 3))

        points = np.asarray(grasp.points_Ns, dtype=float)
        self._kinematics(hand)
        self._p_track = self._to_distal(points)  # the fingertips the pose is fitted to
        pose0 = np.asarray(grasp.palm_T_object, dtype=float)
        R0 = rotation_of(pose0)
        self._points_B = (points - pose0[:3]) @ R0  # R0ᵀ (p − o0), row-wise
        self._reader = reader = ContactReader(hand.m, index, fingers)
        self._d = hand.d
        reader.read(hand.d)
        if not reader.touching.all():
            lost = [f for f, t in zip(fingers, reader.touching, strict=True) if not t]
            raise ValueError(f"object_stiffness: fingers {lost} do not touch the object")
        self._normals_B = -reader.normal @ R0  # inward normals, object frame
        self._w_weight = np.zeros(6)
        if self.config.compensate_weight:
            body = mujoco.mj_name2id(hand.m, mujoco.mjtObj.mjOBJ_BODY, OBJECT_BODY)
            self._w_weight[:3] = -hand.m.body_mass[body] * hand.m.opt.gravity
        self.set_goal(ObjectGoal(pose0.copy(), float(grasp.grip_n)))

    def _to_distal(self, points_Ns: np.ndarray) -> np.ndarray:
        """Points (nf, 3) of {N_s} in their fingers' distal joint frames, at the last
        kinematics."""
        T = self._distal_T
        return np.einsum("kji,kj->ki", T[:, :3, :3], points_Ns - T[:, :3, 3])

    # --- object level -----------------------------------------------------------------

    def set_goal(self, goal: ObjectGoal) -> None:
        """The object level (R2 paper eqs. 9–14) at the state of the last physics step.

        The object pose is fitted to the fingertip points of the start (fixed to the distal
        links); the forces are distributed over, and applied at, the contact points MuJoCo
        measures now (a fingertip tactile sensor: the pads roll on the object, and the
        internal forces of eq. 12 produce no moment only about the true contact points).
        """
        self.goal = goal
        self._since_goal = 0
        T = self._distal_T
        tracked = np.einsum("kij,kj->ki", T[:, :3, :3], self._p_track) + T[:, :3, 3]
        pose = fit_object_pose(self._points_B, tracked)
        self.palm_T_estimate[:] = pose
        reader = self._reader
        reader.read(self._d)
        if reader.touching.any():
            touching = reader.touching
            self._p_local[touching] = self._to_distal(reader.point)[touching]
            self.x[touching] = reader.point[touching]
        x = self.x
        R = rotation_of(pose)
        o = pose[:3]
        w = self.K_obj @ pose_error(goal.palm_T_object, pose) + self._w_weight
        centre = contact_plane_centre(x, o)
        n = centre_internal_forces(x, centre)
        normals = self._normals_B @ R.T
        self.last = grip_distribution(grasp_matrix(x, o, check_finite=False), w, n, normals,
                                      goal.grip_n, self._f_floor)
        self.x_d[:] = fingertip_setpoints(x, self.last.forces, self.K_x, centre)

    # --- low level --------------------------------------------------------------------

    def _kinematics(self, hand: SlaveHand) -> None:
        """Pinocchio at the measured joints: Jacobians and distal poses; the fingertips."""
        pin.computeJointJacobians(self._model, self._data, hand.q_full)
        oMi = self._data.oMi
        for k, j in enumerate(self._distal):
            self._distal_T[k] = oMi[j].homogeneous
        fingertip_kernel(self._data.J, self._first, self._C_finger, self._distal_T,
                         self._p_local, self.x, self.J_act)

    def torque_into(self, hand: SlaveHand, out: np.ndarray) -> None:
        """The low level (module doc) into ``out`` (15,), with the gravity torques
        ``hand.tau_gravity`` the hand refreshed from its Pinocchio model for this step
        (slave_hand/torque_control.py); runs the object level itself when no goal came for one
        mapping cycle."""
        self._kinematics(hand)
        self._since_goal += 1
        if self._since_goal > self.period_steps and self.goal is not None:
            self.set_goal(self.goal)
        cfg = self.config
        low_level_kernel(self.x, self.J_act, self.x_d, self._finger_cols, cfg.k_fingertip,
                         cfg.damping, hand.d.qpos, hand.d.qvel, self._act, self._idle,
                         self._q_hold, cfg.idle_kq, cfg.idle_dq, self._q_min, self._q_max,
                         cfg.k_limit, cfg.limit_zone, self._tau_max, hand.tau_gravity,
                         self.tau_limit, out)

    def stiffness(self) -> np.ndarray:
        """K_obj (6, 6), the designed object stiffness (R2 paper eq. 9)."""
        return self.K_obj.copy()

    def grip_compliance(self) -> float:
        """n / k_x: the grip's internal forces are set-point offsets of the n fingertip springs
        K_x (R2 paper eq. 14), energy ½ n g² / k_x."""
        return len(self.fingers) / float(self.K_x[0, 0])


@warms
def _warm_up() -> None:
    """Both kernels once, on scratch arrays of the per-step argument types (Pinocchio's data.J
    is column-major)."""
    nf = 3
    x, J = np.zeros((nf, 3)), np.zeros((nf, 3, 3))
    fingertip_kernel(np.zeros((6, 20), order="F"), np.array([0, 4, 8], dtype=np.int64),
                     np.zeros((4, 3)), np.zeros((nf, 4, 4)), np.zeros((nf, 3)), x, J)
    n = 3 * len(FINGERS)
    low_level_kernel(x, J, np.zeros((nf, 3)), np.arange(9, dtype=np.int64).reshape(3, 3), 1.0,
                     0.0, np.zeros(27), np.zeros(26), np.arange(n, dtype=np.int64),
                     np.zeros(n, dtype=np.bool_), np.zeros(n), 1.0, 0.0, np.zeros(n),
                     np.ones(n), 1.0, 0.1, np.ones(n), np.zeros(n), np.zeros(n), np.zeros(n))
