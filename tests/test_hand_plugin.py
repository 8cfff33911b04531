"""The slave-hand interface: every registered hand implements it, the node runs on it.

The node may not reach past the interface into a hand's simulation: its source names no
MuJoCo, Pinocchio or hand module, only the interface and the registry.
"""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from slave_hand.config import SlaveConfig
from slave_hand.controllers import CONTROLLERS
from slave_hand.hand_plugin import SlaveHandPlugin
from slave_hand.registry import BUILDERS, build_hand

NODE = Path(__file__).resolve().parents[1] / "slave_hand" / "node.py"


def _imports(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            out.add(node.module or "")
    return out


def test_the_node_knows_only_the_interface_and_the_registry():
    hands = {m for m in _imports(NODE) if m.startswith("slave_hand.")}
    assert hands == {"slave_hand.config", "slave_hand.hand_plugin", "slave_hand.registry"}
    assert not {"mujoco", "slave_hand.hand", "slave_hand.dlr_plugin"} & _imports(NODE)


@pytest.mark.parametrize(("name", "controller"), [
    (hand, controller) for hand in sorted(BUILDERS)
    for controller, spec in CONTROLLERS.items() if hand in spec.hands])
def test_every_registered_hand_implements_the_interface(name, controller):
    hand = build_hand(SlaveConfig(hand=name, controller=controller))
    assert isinstance(hand, SlaveHandPlugin)
    assert hand.name == name and hand.model_file.is_file()
    assert hand.dim in (2, 3)
    contacts = hand.read_contacts()
    nf = len(hand.fingers)
    assert contacts.touching.shape == (nf,) and contacts.touching.all()
    assert contacts.point.shape == contacts.normal.shape == contacts.force.shape == (nf, hand.dim)
    np.testing.assert_allclose(np.linalg.norm(contacts.normal, axis=1), 1.0)
    cols = np.concatenate(hand.finger_columns)
    assert sorted(cols.tolist()) == list(range(hand.n_columns))
    J = hand.contact_jacobian(contacts.point.copy())
    assert J.shape == (nf * hand.dim, hand.n_columns)
    for k, c in enumerate(hand.finger_columns):  # block per finger
        others = np.setdiff1d(np.arange(hand.n_columns), c)
        assert np.all(J[k * hand.dim:(k + 1) * hand.dim][:, others] == 0.0)
    assert hand.sensed_torques().shape == (hand.n_columns,)
    port = hand.port()
    n = port.reference.shape[0]
    assert port.measured.shape == port.stiffness.shape == port.lower.shape == (n,)
    assert np.all(port.stiffness > 0) and np.all(port.lower < port.upper)
    pose = hand.object_pose()
    assert pose.shape == (7,) and np.linalg.norm(pose[3:]) == pytest.approx(1.0)
    q, q_ref = hand.joint_telemetry()
    assert isinstance(q, list) and isinstance(q_ref, list)
    before = port.reference.copy()
    hand.apply(np.zeros(n))
    np.testing.assert_array_equal(hand.port().reference, before)
    hand.step()


def test_an_unknown_hand_is_named():
    cfg = SlaveConfig()
    object.__setattr__(cfg, "hand", "no_such_hand")  # past the field's own check, on purpose
    with pytest.raises(ValueError, match="slave.hand 'no_such_hand' is not one of"):
        build_hand(cfg)
