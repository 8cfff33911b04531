"""The object stiffness controller's scenario keys (slave.object_stiffness.*) and its checks."""

from __future__ import annotations

from pathlib import Path

import pytest

from contract.errors import InputError
from slave_hand.config import SlaveConfig
from slave_hand.controllers import CONTROLLERS, build_controller, is_torque_controller
from slave_hand.object_stiffness_controller import ObjectStiffnessController
from teleop_app.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
RIGID = ROOT / "scenarios" / "rigid_motion.toml"


def test_the_controller_is_registered_for_the_dlr_hand():
    assert CONTROLLERS["object_stiffness"].hands == ("dlr_hit_ii",)
    assert is_torque_controller("object_stiffness")
    built = build_controller(SlaveConfig(controller="object_stiffness"))
    assert isinstance(built, ObjectStiffnessController) and built.name == "object_stiffness"


def test_keys_are_set_from_the_command_line_and_from_a_table(tmp_path):
    cfg = load_scenario(RIGID, ["slave.controller=object_stiffness",
                                "slave.object_stiffness.k_translation=500",
                                "slave.object_stiffness.compensate_weight=false"]).configs
    assert cfg.slave.controller == "object_stiffness"
    assert cfg.slave.object_stiffness.k_translation == 500.0
    assert cfg.slave.object_stiffness.compensate_weight is False
    assert cfg.slave.object_stiffness.k_rotation == 0.3  # the others keep their defaults
    path = tmp_path / "s.toml"
    squeeze = (ROOT / "scenarios" / "squeeze.toml").read_text()
    path.write_text(squeeze + "\n[slave.object_stiffness]\nf_grip_min = 0.6\n")
    assert load_scenario(path).configs.slave.object_stiffness.f_grip_min == 0.6


@pytest.mark.parametrize(("override", "message"), [
    ("slave.object_stiffness.k_translation=-1", "slave.object_stiffness.k_translation: -1"),
    ("slave.object_stiffness.k_translation=2500", "below 2 k_fingertip"),
    ("slave.object_stiffness.limit_zone=0.5", "slave.object_stiffness.limit_zone"),
    ("slave.object_stiffness.stiffness=1", "slave.object_stiffness.stiffness: unknown key"),
    ("slave.controller=stiff", "slave.controller"),
])
def test_bad_values_name_the_key(override, message):
    with pytest.raises(InputError, match=message):
        load_scenario(RIGID, [override])


def test_a_torque_controller_needs_the_dlr_hand():
    with pytest.raises(InputError, match="object_stiffness"):
        load_scenario(ROOT / "scenarios" / "pinch_step.toml", ["slave.controller=object_stiffness"])
