"""The DLR-HIT Hand II under a torque controller (slave_hand.hand_plugin.SlaveHandPlugin).

:class:`DlrTorqueHand` is :class:`slave_hand.dlr_plugin.DlrHitHand` (contacts, contact
Jacobian, torque sensing, walls, analysis) whose physics step runs the
:class:`slave_hand.torque_control.TorqueController` that ``slave.controller`` names instead
of the joint impedance. The grasp is acquired under joint impedance as always; the controller
then takes it over where it is.

- **Reference** r = (o_d (3), φ_d (3), g_d (1)): the desired object position in {N_s}, the
  rotation vector of the desired orientation relative to the start orientation, and the grip
  (RMS internal force per fingertip, N). The hand maps the object step itself
  (``maps_forward`` False): the step is the cycle's Δu = [Δo; Δφ] and the grip step
  Δg = −k_IF s_f Δd_m (the squeeze gain of telemanipulation eq. 11 and s_f of eq. 10), the
  grip inside ``slave.ipc.grip_range``; :meth:`DlrTorqueHand.apply` adds it and hands the
  goal to the controller (``set_goal``, once per mapping cycle).
- **Passivity port**: a spring between r and the measured x (the object's position and
  rotation vector from the start, MuJoCo's object pose; the grip of the measured contact
  forces along the controller's internal-force direction) with the controller's designed
  stiffness: the diagonal of ``stiffness()`` for the pose, ``grip_compliance()`` for the grip
  (IPC: n/k_c, n coupling springs sharing the internal force of a grip error Δg).
- **Sensing**: the joint torque sensors still read the drive torques minus gravity, so the
  backward map's λ = (Jᵀ)# τ (telemanipulation eq. 12) is unchanged.
- **Telemetry**: q as measured; q_ref the joint references of the non-grasping fingers
  (held by joint impedance) and, for the grasping fingers, the measured q (a torque
  controller has no joint reference).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from mapping.ipc import internal_force_direction
from mapping.pose import quat_wxyz, rotation_of
from mapping.slave_mapping import SlaveCycle
from slave_hand.config import SlaveConfig
from slave_hand.controllers import build_controller
from slave_hand.dlr_plugin import DlrHitHand
from slave_hand.grasp_acquisition import settled_grasp
from slave_hand.hand_plugin import Port
from slave_hand.torque_control import HeldGrasp, ObjectGoal, TorqueController


class DlrTorqueHand(DlrHitHand):
    """The DLR-HIT Hand II holding the object under a torque controller (module doc)."""

    maps_forward = False

    def __init__(self, config: SlaveConfig, controller: TorqueController | None = None) -> None:
        super().__init__(config)
        built = controller if controller is not None else build_controller(config)
        if built is None:
            raise ValueError(f"slave.controller {config.controller!r} is no torque controller")
        self.controller: TorqueController = built
        ipc = config.ipc
        self._squeeze_gain = float(config.k_if) if config.internal_forces else 0.0
        self._grip_range = tuple(float(v) for v in ipc.grip_range)
        self._travel, self._tilt = float(ipc.travel), float(ipc.tilt)
        self._e = np.zeros(3 * len(self.fingers))

    def acquire(self) -> None:
        sim = self.sim
        sim.use_controller(None)
        self.grasp = settled_grasp(sim, self.config)
        reader = self.read_contacts()
        points, normals = reader.point.copy(), reader.normal.copy()
        pose = self.object_pose().copy()
        inward = -normals.reshape(-1)
        self._e = internal_force_direction(points, inward, pose[:3])
        n = len(self.fingers)
        grip = float(self._e @ reader.force.reshape(-1)) / np.sqrt(n)
        lo, hi = self._grip_range
        self.controller.start(sim, HeldGrasp(self.fingers, points, pose, grip, normals))
        sim.use_controller(self.controller)
        self._p0, self._R0 = pose[:3].copy(), rotation_of(pose)
        self._p_d, self._R_d, self._grip = pose[:3].copy(), self._R0.copy(), grip
        self.lower = np.concatenate([self._p0 - self._travel, np.full(3, -self._tilt),
                                     [min(lo, grip)]])
        self.upper = np.concatenate([self._p0 + self._travel, np.full(3, self._tilt),
                                     [max(hi, grip)]])

    # --- the reference: object pose and grip --------------------------------------------

    def _reference(self) -> np.ndarray:
        return np.concatenate([self._p_d, pin.log3(self._R_d @ self._R0.T), [self._grip]])

    def reference_step(self, cycle: SlaveCycle, du_Ns: np.ndarray, dd_m: float,
                       s_f: float) -> np.ndarray:
        """(Δo, Δφ, Δg): the object step Δu and Δg = −k_IF s_f Δd_m inside the grip range."""
        lo, hi = self.lower[6], self.upper[6]
        grip = min(max(self._grip - self._squeeze_gain * s_f * dd_m, lo), hi)
        return np.concatenate([du_Ns[:6], [grip - self._grip]])

    def measured_grip(self) -> float:
        """The grip of the last contact reading: the contact forces along the controller's
        internal-force direction, RMS per fingertip, N."""
        return float(self._e @ self._reader.force.reshape(-1)) / np.sqrt(len(self.fingers))

    def port(self) -> Port:
        pose = self.object_pose()
        measured = np.concatenate([pose[:3], pin.log3(rotation_of(pose) @ self._R0.T),
                                   [self.measured_grip()]])
        k = np.concatenate([np.diag(self.controller.stiffness()),
                            [self.controller.grip_compliance()]])
        return Port(self._reference(), measured, k, None, self.lower, self.upper)

    def apply(self, step: np.ndarray) -> None:
        self._p_d = np.clip(self._p_d + step[:3], self.lower[:3], self.upper[:3])
        if np.any(step[3:6]):
            self._R_d = pin.exp3(np.asarray(step[3:6], dtype=float)) @ self._R_d
        self._grip = min(max(self._grip + float(step[6]), self.lower[6]), self.upper[6])
        self.controller.set_goal(ObjectGoal(np.concatenate([self._p_d, quat_wxyz(self._R_d)]),
                                            self._grip))

    def goal(self) -> ObjectGoal:
        """The goal the controller was last given."""
        return ObjectGoal(np.concatenate([self._p_d, quat_wxyz(self._R_d)]), self._grip)

    def joint_telemetry(self) -> tuple[list[float], list[float]]:
        sim = self.sim
        q_ref = sim.q_ref.copy()
        q_ref[self.cols] = sim.q_act[self.cols]
        return sim.q_full.tolist(), q_ref.tolist()
