"""The slave controllers by name: ``slave.controller`` chooses how the hand realises the
object command.

"object_mapping" (the default) is the slave mapping's joint-reference steps under the hand's
own low-level controller (the DLR hand's joint impedance); every other entry is a
:class:`slave_hand.torque_control.TorqueController` on the DLR-HIT Hand II, named by the
``"module:attribute"`` of its builder (``builder(slave_config) -> controller``) and imported
only when chosen (a slave process imports only the controller it runs; the config, which
reads the names here, imports no controller). Adding one: its module and one entry of
:data:`CONTROLLERS`. The DLR hand's plugin (``slave_hand.registry``) runs a torque controller
behind ``slave_hand.dlr_torque_plugin``.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any, NamedTuple


class ControllerSpec(NamedTuple):
    """A controller as the config and the registry see it."""

    hands: tuple[str, ...]  # the slave.hand values it runs on
    builder: str | None  # "module:attribute" of builder(config); None: joint references
    help: str  # one line for the docs


#: slave.controller -> its spec.
CONTROLLERS: Mapping[str, ControllerSpec] = MappingProxyType({
    "object_mapping": ControllerSpec(("dlr_hit_ii", "soft_pinch"), None,
                                     "joint-reference steps of the slave mapping"),
    "ipc": ControllerSpec(("dlr_hit_ii",), "slave_hand.ipc_controller:IpcController.of",
                          "Intrinsically Passive Controller"),
    "object_stiffness": ControllerSpec(
        ("dlr_hit_ii",), "slave_hand.object_stiffness_controller:ObjectStiffnessController",
        "object stiffness with a minimum grip (R2 paper)"),
})


def hand_rule(controller: str, hand: str) -> str | None:
    """Why ``controller`` cannot run on ``hand``, or None."""
    spec = CONTROLLERS.get(controller)
    if spec is None or hand in spec.hands:
        return None
    return f"{controller!r} runs on slave.hand {' or '.join(map(repr, spec.hands))}, not {hand!r}"


def is_torque_controller(controller: str) -> bool:
    """Whether ``controller`` commands the joint torques (else: joint references)."""
    return CONTROLLERS[controller].builder is not None


def build_controller(config: Any) -> Any:
    """The slave_hand.torque_control.TorqueController ``config.controller`` names, for the
    slave config ``config`` (None: the joint-reference path)."""
    builder = CONTROLLERS[config.controller].builder
    if builder is None:
        return None
    module, _, attribute = builder.partition(":")
    target: Any = importlib.import_module(module)
    for name in attribute.split("."):
        target = getattr(target, name)
    return target(config)
