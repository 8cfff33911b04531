"""The torque-controller interface: slave controllers that command the joint torques.

``slave.controller`` chooses how the slave realises the operator's object command on the
DLR-HIT Hand II. The default controller, "object_mapping", realises it with joint impedance
on joint-reference steps: the slave mapping (telemanipulation eqs. 9–11) turns the object
step into Δq_s and :class:`slave_hand.controller.JointImpedance` tracks q_ref at the physics
rate. A torque controller instead computes the actuated joint torques itself from the
object's desired pose and grip at the physics rate (e.g. the Intrinsically Passive
Controller, slave_hand/ipc_controller.py).

A :class:`TorqueController` has two rates:

- :meth:`TorqueController.set_goal`, once per slave mapping cycle: the object level (the
  desired object pose and grip, and whatever the controller recomputes once per cycle);
- :meth:`TorqueController.torque_into`, once per physics period: the low level (the
  actuated joint torques, gravity compensation included, saturated at τ_max).

:meth:`TorqueController.start` takes over a held grasp (:class:`HeldGrasp`) without moving
it: the goal is the start pose and grip. :meth:`TorqueController.stiffness` is the object
stiffness the controller is designed to have at the current grasp (the passivity port's
spring, and the docs' numbers).

The grip ``grip_n`` is the RMS over the fingertips of the internal force: ‖y‖ = √N grip_n
for the internal force y (3N,) of N fingertips (the null-space part of the contact forces).
:class:`slave_hand.hand.SlaveHand` refreshes ``hand.tau_gravity`` (Cᵀ g(q), the gravity model
its torque sensors subtract too) before each :meth:`TorqueController.torque_into`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from slave_hand.hand import SlaveHand


class ObjectGoal(NamedTuple):
    """What the object level asks of a torque controller."""

    palm_T_object: np.ndarray  # (7,) desired [x y z qw qx qy qz] of the object in {N_s}
    grip_n: float  # desired grip: the internal (squeezing) force per fingertip, N


class HeldGrasp(NamedTuple):
    """The grasp a torque controller takes over (the acquired, settled grasp)."""

    fingers: tuple[str, ...]  # grasping fingers, contact order
    points_Ns: np.ndarray  # (nf, 3) fingertip contact points at the start, {N_s}
    palm_T_object: np.ndarray  # (7,) measured object pose at the start
    grip_n: float  # grip at the start, N
    normals_Ns: np.ndarray | None = None  # (nf, 3) outward object normals at the contacts


@runtime_checkable
class TorqueController(Protocol):
    """A slave controller commanding the actuated joint torques (module doc)."""

    name: str  # the registry name (slave.controller)

    def start(self, hand: SlaveHand, grasp: HeldGrasp) -> None:
        """Take over the held grasp at the current state; the goal is the start pose and
        grip (nothing moves)."""
        ...

    def set_goal(self, goal: ObjectGoal) -> None:
        """The object level, at the slave mapping rate: whatever runs once per mapping
        cycle runs here."""
        ...

    def torque_into(self, hand: SlaveHand, out: np.ndarray) -> None:
        """The low level, at the physics rate: the actuated joint torques (15,) into
        ``out``, gravity compensation included, |τ| ≤ τ_max."""
        ...

    def stiffness(self) -> np.ndarray:
        """(6, 6) designed object stiffness at the current grasp ([N/m, N·m/rad] blocks),
        for the passivity port and the docs."""
        ...

    def grip_compliance(self) -> float:
        """c (m/N): a grip error Δg stores ½ c Δg² in the controller's springs (the grip
        axis of the passivity port)."""
        ...
