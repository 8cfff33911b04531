"""Kernel state layouts (mapping/layout.py) and the device status codes (devices/status.py).

Every layout of every kernel package tiles its array: fields contiguous from 0 to SIZE,
never overlapping, nested layouts where their outer field is, and a passivity side's modes
keep the side's head at its offsets. The device kernels return
DeviceStatus values as plain ints (a boxed enum costs microseconds per step) and the faults
raise the error they name.
"""

import importlib
import math
import pkgutil

import numpy as np
import pytest

from contract.errors import DeviceError, Unreachable
from contract.messages import ForceCommand
from devices.config import MasterConfig, OperatorConfig
from devices.node import DeviceNode, node_step
from devices.omega3 import kernel_array
from devices.status import FIRST_FAULT, LABELS, LEG_OUT_OF_REACH, DeviceStatus
from mapping.jit import KERNEL_PACKAGES, njit
from mapping.layout import Layout, layout
from passivity.layout import MASTER, MASTER_TANKS, MASTER_TDPA, SLAVE, SLAVE_TANKS, SLAVE_TDPA


def _layouts() -> dict[str, Layout]:
    """Every layout a module of a kernel package declares, by its name."""
    found: dict[str, Layout] = {}
    for package in KERNEL_PACKAGES:
        pkg = importlib.import_module(package)
        for info in pkgutil.iter_modules(pkg.__path__, package + "."):
            for value in vars(importlib.import_module(info.name)).values():
                if isinstance(value, Layout):
                    assert found.setdefault(type(value).__name__, value) is value, (
                        f"two layouts named {type(value).__name__}")
    return found


LAYOUTS = _layouts()


def _check_tiles(lay: Layout, base: int, flat: dict[str, int], prefix: str) -> None:
    at = 0
    for f in lay.fields:
        assert f.offset == at, f"{type(lay).__name__}.{f.name} starts at {f.offset}, not {at}"
        assert f.size >= 0
        assert flat[prefix + f.name] == base + f.offset
        if f.nested is not None:
            assert f.nested.SIZE == f.size
            _check_tiles(f.nested, base + f.offset, flat, prefix + f.name + "_")
        at += f.size
    assert at == lay.SIZE


def test_the_devices_declare_their_state_as_layouts():
    assert {"MX", "MP", "MF", "FINGER", "TARGET", "LT", "GEOMETRY", "DS", "DP", "READINGS",
            "WINDOW_ROW", "IO", "NODE", "WAYPOINT", "WB", "LP", "MEAN", "MS", "ROWS",
            "FEEDBACK", "OBJECT"} <= set(LAYOUTS)
    # chained across files by nesting: the driver keeps the mechanism's state first and the
    # motor force right after its own fields, the node keeps the driver's
    ds, node = LAYOUTS["DS"], LAYOUTS["NODE"]
    assert ds.mech == LAYOUTS["DP"].mech == 0  # the mechanism kernels read MX, MP at the front
    assert ds.finger == ds.motor + LAYOUTS["MF"].SIZE
    assert node.state_finger_target_v == node.state + ds.finger_target_v


def test_the_passivity_layer_declares_its_state_as_layouts():
    assert {"Flow", "Tank", "Observer", "Master", "MasterTanks", "MasterTdpa", "Slave",
            "SlaveTanks", "SlaveTdpa"} <= set(LAYOUTS)
    # a kernel shared by a side's modes reads the head's fields where each mode keeps them
    for head, modes in ((MASTER, (MASTER_TANKS, MASTER_TDPA)), (SLAVE, (SLAVE_TANKS, SLAVE_TDPA))):
        for mode in modes:
            assert mode.fields[:len(head.fields)] == head.fields
            assert all(getattr(mode, f) == getattr(head, f) for f in head._fields[:-1])
    assert MASTER_TANKS.plans == MASTER_TANKS.SIZE  # the tail of the plans
    assert MASTER_TANKS.tank_level == MASTER_TANKS.tank + LAYOUTS["Tank"].level


@pytest.mark.parametrize("name", sorted(LAYOUTS))
def test_every_layout_is_contiguous_and_never_overlaps(name):
    lay = LAYOUTS[name]
    flat = lay._asdict()
    _check_tiles(lay, 0, flat, "")
    covered = np.zeros(lay.SIZE, dtype=int)
    for f in lay.fields:
        covered[f.offset:f.offset + f.size] += 1
    assert (covered == 1).all()
    for field, sl in lay.slices._asdict().items():
        assert sl.start == flat[field] and 0 <= sl.start <= sl.stop <= lay.SIZE


def test_a_nested_layout_is_one_composition():
    inner = layout("Inner", p=3, v=3)
    outer = layout("Outer", head=1, inner=inner, tail=2, rest=0)
    assert (outer.head, outer.inner, outer.inner_p, outer.inner_v, outer.tail, outer.rest,
            outer.SIZE) == (0, 1, 1, 4, 7, 9, 9)
    assert outer.slices.inner_v == slice(4, 7) and outer.slices.inner == slice(1, 7)
    packed = outer.pack(head=1.0, inner_p=(2, 3, 4), inner_v=[5, 6, 7], tail=(8, 9))
    assert packed.tolist() == [1, 2, 3, 4, 5, 6, 7, 8, 9]
    assert outer.pack(head=0, inner=inner.pack(p=(1, 2, 3), v=(4, 5, 6)),
                      tail=(0, 0))[outer.slices.inner_v].tolist() == [4, 5, 6]


def test_pack_sets_every_element_exactly_once():
    lay = layout("Lay", a=1, b=2)
    with pytest.raises(ValueError, match=r"fields not set exactly once: \['b'\]"):
        lay.pack(a=1.0)
    with pytest.raises(ValueError, match="Lay.b holds 2 values, got 3"):
        lay.pack(a=1.0, b=(1, 2, 3))
    with pytest.raises(ValueError, match="no field 'c'"):
        lay.pack(a=1.0, b=(1, 2), c=3)


def test_fields_by_name():
    lay = layout("Lay", a=1, b=layout("Inner", c=1, d=2), e=1)
    state = np.arange(float(lay.SIZE + 1))
    assert (lay.offset("a"), lay.offset("b"), lay.offset("b_d"), lay.offset("e")) == (0, 1, 2, 4)
    assert lay.view(state, "b_d").tolist() == [2.0, 3.0] and lay.view(state, "b").size == 3
    lay.view(state, "b_d")[:] = -1.0  # a view
    assert state[2:4].tolist() == [-1.0, -1.0]
    assert lay.run(state, "a", "b_c").tolist() == [0.0, 1.0]
    with pytest.raises(ValueError, match="not consecutive"):
        lay.run(state, "a", "e")
    with pytest.raises(ValueError, match="not consecutive"):
        lay.run(state, "b_c", "b_d")  # b_d holds 2
    with pytest.raises(ValueError, match="no field 'count'"):
        lay.offset("count")
    new = lay.new(2, {"a": 1.0, "b_d": (2.0, 3.0), "e": 4.0})
    assert new.tolist() == [1.0, 0.0, 2.0, 3.0, 4.0, 0.0, 0.0]
    assert lay.new().tolist() == [0.0] * lay.SIZE


def test_extend_keeps_the_fields_and_a_tail_ends_a_layout():
    head = layout("Head", a=1, b=layout("Inner", c=2))
    mode = head.extend("Mode", d=1, plans=0)
    assert type(mode).__name__ == "Mode" and mode.fields[:2] == head.fields
    assert (mode.a, mode.b_c, mode.d, mode.plans, mode.SIZE) == (0, 1, 3, 4, 4)
    assert mode.new(3)[mode.plans:].size == 3  # the tail: what follows SIZE
    with pytest.raises(ValueError, match="ends in plans, a tail of any length"):
        mode.extend("More", e=1)
    with pytest.raises(ValueError, match=r"already has \['a'\]"):
        head.extend("Again", a=1)


def test_layout_rejects_what_cannot_be_a_field():
    with pytest.raises(ValueError, match="cannot name a field"):
        layout("Bad", SIZE=1)
    with pytest.raises(ValueError, match="cannot name a field"):
        layout("Bad", _hidden=1)
    for method in ("offset", "view", "new", "run", "extend"):
        with pytest.raises(ValueError, match="cannot name a field"):
            layout("Bad", **{method: 1})
    with pytest.raises(ValueError, match="size >= 0"):
        layout("Bad", a=-1)
    with pytest.raises(ValueError, match="size >= 0"):
        layout("Bad", a=1.5)
    with pytest.raises(ValueError, match="collide"):
        layout("Bad", a_b=1, a=layout("Inner", b=1))


def test_a_kernel_reads_a_layout_as_a_constant():
    lay = layout("Lay", a=2, b=layout("Inner", c=1, d=2))

    @njit
    def read(x):
        return x[lay.b_d + 1] - x[lay.a]

    assert read(np.arange(float(lay.SIZE))) == 4.0


def test_device_status_names_every_code_once():
    assert LABELS == ("ok", "watchdog", "brake", "velocity_trip")
    assert [s.value for s in DeviceStatus] == list(range(len(DeviceStatus)))
    assert all(s >= FIRST_FAULT for s in (*LEG_OUT_OF_REACH, DeviceStatus.SINGULAR,
                                          DeviceStatus.REFUSED))


def _node():
    return DeviceNode.from_config("thumb", MasterConfig(), OperatorConfig())


def test_the_node_kernel_returns_a_plain_int():
    node = _node()
    code = node_step(kernel_array(node._mem), 0.0, 1e-3, True, True, 0.0, 0.0, 0.0)
    assert type(code) is int and code == DeviceStatus.OK
    code = node_step(kernel_array(node._mem), 0.0, 1e-3, True, True, math.nan, 0.0, 0.0)
    assert type(code) is int and code == DeviceStatus.REFUSED


def test_the_node_raises_the_fault_its_kernel_names():
    node = _node()
    node.step(0.0, {"master/force_thumb": ForceCommand(f_Nm=[0.0, 0.0, 0.0], seq=1)})
    node.device.mechanism.p_D = (0.0, 0.0, -0.5)  # far above the reach of every leg
    with pytest.raises(Unreachable, match="out of reach of leg 0"):
        node.step(1e-3, {})
    node = _node()
    node.device.close()
    with pytest.raises(DeviceError, match="not open"):
        node.step(0.0, {"master/force_thumb": ForceCommand(f_Nm=[0.0, 0.0, 0.0], seq=1)})
