"""The simulated hand: MuJoCo physics + joint impedance + torque sensors, one period per step.

:class:`SlaveHand` owns one ``MjData`` and the actuated joint references q_ref (15,). Each
:meth:`step` computes the impedance torques at the current state (gravity from Pinocchio)
and advances MuJoCo by one physics period; :meth:`read_torques` samples the torque sensors.
Everything above it (grasp acquisition, the node's slave mapping) only changes q_ref.
With a :class:`~slave_hand.torque_control.TorqueController` set (:meth:`SlaveHand.
use_controller`), :meth:`step` writes that controller's torques into ``ctrl`` instead.
"""

from __future__ import annotations

from typing import Protocol

import mujoco
import numpy as np

from slave_hand.config import SlaveConfig
from slave_hand.contacts import FingerContact, fingertip_contacts
from slave_hand.controller import JointImpedance
from slave_hand.kinematics import HandKinematics
from slave_hand.model import HandModel, coupled_torque_kernel
from slave_hand.sensing import TorqueReading, TorqueSensors


class PhysicsRateTorques(Protocol):
    """What :meth:`SlaveHand.step` needs of a :class:`slave_hand.torque_control.
    TorqueController` (named structurally: that module refers to this one)."""

    def torque_into(self, hand: SlaveHand, out: np.ndarray) -> None: ...


class SlaveHand:
    """One simulated DLR-HIT Hand II with its object, under joint impedance control."""

    def __init__(self, hand: HandModel, config: SlaveConfig) -> None:
        self.hand = hand
        self.m = hand.mj
        self.d = mujoco.MjData(self.m)
        self.kin = HandKinematics(hand)
        C = hand.index.C
        self._act = hand.index.act_joints
        self.controller = JointImpedance(config.kq, config.dq, hand.tau_max)
        self.sensors = TorqueSensors(
            C, config.torque_noise_std, config.torque_bias_std, config.seed
        )
        self.q_ref = np.zeros(C.shape[1])
        self.tau_gravity = np.zeros(C.shape[1])
        # views into the MjData buffers (they never move): no per-step property lookups
        self._qpos, self._qvel = self.d.qpos, self.d.qvel
        self._q_full = self.d.qpos[: hand.index.nq_hand]
        self.tau_cmd = self.d.ctrl  # actuators are the actuated joints, in order (load_hand)
        self.torque_controller: PhysicsRateTorques | None = None  # None: joint impedance

    def use_controller(self, controller: PhysicsRateTorques | None) -> None:
        """Run ``controller`` at the physics rate instead of the joint impedance (None: back
        to the joint impedance on q_ref)."""
        self.torque_controller = controller

    @property
    def q_full(self) -> np.ndarray:
        return self._q_full

    @property
    def q_act(self) -> np.ndarray:
        """Measured actuated joint angles (abd, proximal, medial per finger), (15,)."""
        return self._qpos[self._act]

    def set_reference(self, q_ref: np.ndarray) -> None:
        """q_ref clipped to the joint ranges (a reference beyond a stop only loads the stop)."""
        np.minimum(np.maximum(q_ref, self.hand.q_min), self.hand.q_max, out=self.q_ref)

    def set_configuration(self, q_act: np.ndarray) -> None:
        """Place the hand at rest at q_act (coupled distal joints follow) and hold it there."""
        nq = self.hand.index.nq_hand
        self.d.qpos[:nq] = self.hand.index.C @ q_act
        self.d.qvel[:nq] = 0.0
        self.set_reference(q_act)
        self.refresh()

    def refresh(self) -> None:
        """Recompute the derived quantities after the state was set."""
        mujoco.mj_forward(self.m, self.d)
        self.kin.gravity_actuated(self._q_full, self.tau_gravity)

    def read_torques(self) -> TorqueReading:
        """Sample the joint torque sensors (the drive torques of the last physics step)."""
        return self.sensors.read(self.d, self.tau_gravity)

    def read_external_torques(self, cols: np.ndarray) -> np.ndarray:
        """``read_torques().external[cols]`` (cols int64): the node's per-cycle sample."""
        return self.sensors.external(self.d, self.tau_gravity, cols)

    def step(self) -> None:
        """One physics period: gravity model, impedance torques (into ``ctrl``), ``mj_step``;
        with a torque controller, its torques instead of the impedance's."""
        kin = self.kin
        if self.torque_controller is not None:
            coupled_torque_kernel(kin.C, kin.gravity(self._q_full), self.tau_gravity)
            self.torque_controller.torque_into(self, self.tau_cmd)
            mujoco.mj_step(self.m, self.d)
            return
        self.controller.torque_into(self.q_ref, self._qpos, self._qvel, self._act, kin.C,
                                    kin.gravity(self._q_full), self.tau_gravity, self.tau_cmd)
        mujoco.mj_step(self.m, self.d)

    def contacts(self, fingers: tuple[str, ...]) -> dict[str, FingerContact]:
        return fingertip_contacts(self.m, self.d, self.hand.index, fingers)

    def set_support(self, active: bool) -> None:
        """Switch the weld that holds the object before the grasp is acquired."""
        self.d.eq_active[self.hand.index.support_eq] = int(active)

    @property
    def palm_T_object(self) -> np.ndarray:
        """[x y z qw qx qy qz] of the object in {N_s}."""
        a = self.hand.index.object_qpos
        return self.d.qpos[a : a + 7].copy()
