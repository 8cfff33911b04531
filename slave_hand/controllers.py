"""The slave controllers by name: ``slave.controller`` chooses how the hand realises the
object command.

"object_mapping" (the default) is the slave mapping's joint-reference steps under the hand's
own low-level controller (the DLR hand's joint impedance); every other entry is a
:class:`slave_hand.torque_control.TorqueController` on the DLR-HIT Hand II, built lazily (a
slave process imports only the controller it runs). Adding one: a builder and one entry of
:data:`CONTROLLERS`. The DLR hand's plugin (``slave_hand.registry``) runs a torque controller
behind ``slave_hand.dlr_torque_plugin``. No physics is imported here (the config reads the
names).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import TYPE_CHECKING, NamedTuple

if TYPE_CHECKING:
    from slave_hand.config import SlaveConfig
    from slave_hand.torque_control import TorqueController


class ControllerSpec(NamedTuple):
    """A controller as the config and the registry see it."""

    hands: tuple[str, ...]  # the slave.hand values it runs on
    build: Callable[[SlaveConfig], TorqueController] | None  # None: the joint-reference path
    help: str  # one line for the docs


def _ipc(config: SlaveConfig) -> TorqueController:
    from slave_hand.ipc_controller import IpcController

    return IpcController.of(config)


def _object_stiffness(config: SlaveConfig) -> TorqueController:
    from slave_hand.object_stiffness_controller import ObjectStiffnessController

    return ObjectStiffnessController(config)


#: slave.controller -> its spec.
CONTROLLERS: Mapping[str, ControllerSpec] = MappingProxyType({
    "object_mapping": ControllerSpec(("dlr_hit_ii", "soft_pinch"), None,
                                     "joint-reference steps of the slave mapping"),
    "ipc": ControllerSpec(("dlr_hit_ii",), _ipc, "Intrinsically Passive Controller"),
    "object_stiffness": ControllerSpec(("dlr_hit_ii",), _object_stiffness,
                                       "object stiffness with a minimum grip (R2 paper)"),
})


def hand_rule(controller: str, hand: str) -> str | None:
    """Why ``controller`` cannot run on ``hand``, or None."""
    spec = CONTROLLERS.get(controller)
    if spec is None or hand in spec.hands:
        return None
    return f"{controller!r} runs on slave.hand {' or '.join(map(repr, spec.hands))}, not {hand!r}"


def build_controller(config: SlaveConfig) -> TorqueController | None:
    """The torque controller ``config.controller`` names (None: the joint-reference path)."""
    spec = CONTROLLERS[config.controller]
    return None if spec.build is None else spec.build(config)
