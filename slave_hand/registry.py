"""The slave hands by name: ``slave.hand`` chooses the :class:`SlaveHandPlugin` to build.

Each builder imports its hand only when it is chosen, so a slave process loads one hand's
model and kernels. The names and the facts a config needs without building a hand (fingers,
their rule) are ``slave_hand.hand_specs``; the two registries have the same names (a test
says so). Adding a hand: docs/architecture.md, "Add a slave".
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from types import MappingProxyType

import mujoco

from slave_hand.config import SlaveConfig
from slave_hand.controllers import is_torque_controller
from slave_hand.hand_plugin import SlaveHandPlugin


def _dlr_hit_ii(config: SlaveConfig) -> SlaveHandPlugin:
    """The DLR hand under joint impedance, or under the torque controller ``slave.controller``
    names (slave_hand.controllers)."""
    if is_torque_controller(config.controller):
        from slave_hand.dlr_torque_plugin import DlrTorqueHand

        return DlrTorqueHand(config)
    from slave_hand.dlr_plugin import DlrHitHand

    return DlrHitHand(config)


def _soft_pinch(config: SlaveConfig) -> SlaveHandPlugin:
    from slave_hand.pinch_plugin import SoftPinchHand

    return SoftPinchHand(config)


#: slave.hand -> the builder of that hand (not yet holding its grasp).
BUILDERS: Mapping[str, Callable[[SlaveConfig], SlaveHandPlugin]] = MappingProxyType({
    "dlr_hit_ii": _dlr_hit_ii,
    "soft_pinch": _soft_pinch,
})


def _dlr_hit_ii_scene(config: SlaveConfig) -> mujoco.MjSpec:
    from slave_hand.model import hand_spec

    return hand_spec(config.object)


def _soft_pinch_scene(config: SlaveConfig) -> mujoco.MjSpec:
    from slave_hand.pinch_model import MODEL_PATH

    return mujoco.MjSpec.from_file(str(MODEL_PATH))


#: slave.hand -> the MuJoCo model that hand simulates, its object placed as configured
SCENES: Mapping[str, Callable[[SlaveConfig], mujoco.MjSpec]] = MappingProxyType({
    "dlr_hit_ii": _dlr_hit_ii_scene,
    "soft_pinch": _soft_pinch_scene,
})


def scene_xml(config: SlaveConfig) -> str:
    """The composed model of the hand ``config.hand`` names as one MJCF document (what
    MuJoCo's own viewer opens)."""
    spec = SCENES[config.hand](config)
    spec.compile()
    return spec.to_xml()


def build_hand(config: SlaveConfig) -> SlaveHandPlugin:
    """The hand ``config.hand`` names, holding its grasp (:meth:`SlaveHandPlugin.acquire`)."""
    try:
        builder = BUILDERS[config.hand]
    except KeyError:
        raise ValueError(f"slave.hand {config.hand!r} is not one of "
                         f"{', '.join(BUILDERS)}") from None
    hand = builder(config)
    hand.acquire()
    return hand
