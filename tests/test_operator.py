"""Scripted operator: minimum-jerk traces, CSV/keyframe validation naming the bad row, and
the finger impedance letting rendered forces push the finger off its trace."""

import math

import numpy as np
import pytest

from contract.messages import ForceCommand
from devices.config import Keyframe, MasterConfig, OperatorConfig
from devices.node import DeviceNode
from devices.omega3 import FingerLoad
from devices.operator import (
    MAX_TRACE_BYTES,
    TRACE_COLUMNS,
    FingerTrace,
    TraceError,
    operator_trace,
    read_trace_csv,
    trace_from_keyframes,
)
from devices.sdk import SimulatedOmega3

MASTER = MasterConfig()
THUMB, INDEX = (0.0, -0.03, 0.0), (0.0, 0.03, 0.0)


def test_minimum_jerk_passes_waypoints_at_rest_and_matches_its_derivative():
    tr = FingerTrace([0.0, 1.0, 3.0], [(0, 0, 0), (0.02, 0.0, -0.01), (0.0, 0.01, 0.0)])
    for t, p in zip(tr.t, tr.p, strict=True):
        q, v = tr.at(t)
        assert np.allclose(q, p) and np.allclose(v, 0.0)
    assert np.allclose(tr.at(0.5)[0], (0.01, 0.0, -0.005))  # symmetric: half-way at half time
    # peak speed of a minimum-jerk segment is 15/8 of the mean speed
    assert np.linalg.norm(tr.at(0.5)[1]) == pytest.approx(1.875 * math.hypot(0.02, 0.01))
    h = 1e-6
    for t in np.linspace(0.05, 2.95, 13):
        fd = (np.array(tr.at(t + h)[0]) - np.array(tr.at(t - h)[0])) / (2 * h)
        assert np.allclose(tr.at(t)[1], fd, atol=1e-7)
    assert tr.at(-1.0) == (tr.p[0], (0.0, 0.0, 0.0)) and tr.at(9.0) == (tr.p[-1], (0.0, 0.0, 0.0))


HEADER = ",".join(TRACE_COLUMNS)


def _write(tmp_path, rows, header=HEADER):
    path = tmp_path / "trace.csv"
    path.write_text(header + "\n" + "\n".join(",".join(str(v) for v in r) for r in rows) + "\n")
    return path


GOOD = [[0.0, *THUMB, *INDEX], [0.5, 0.01, -0.02, 0.0, 0.01, 0.02, 0.0],
        [1.0, 0.0, -0.03, 0.01, 0.0, 0.03, 0.01]]


def test_csv_trace_loads_each_finger(tmp_path):
    tr = read_trace_csv(_write(tmp_path, GOOD), MASTER)
    assert tr.thumb.t == [0.0, 0.5, 1.0]
    assert np.allclose(tr.index.at(0.5)[0], (0.01, 0.02, 0.0))
    assert np.allclose(tr.thumb.at(1.0)[0], (0.0, -0.03, 0.01))


@pytest.mark.parametrize(("row", "line", "words"), [
    ([0.5, *THUMB, *INDEX], 5, "after the previous"),  # t not strictly increasing
    ([2.0, float("nan"), -0.03, 0.0, *INDEX], 5, "finite"),
    ([2.0, 0.07, -0.03, 0.0, *INDEX], 5, "thumb target"),  # 70 mm along the axis (±55 mm)
    ([2.0, *THUMB, 0.0, 0.12, 0.0], 5, "index target"),  # 90 mm from the index centre (80)
    ([2.0, *THUMB, 0.0, -0.0295, 0.0], 5, "closer than"),
    ([1.0005, *THUMB, *INDEX], 5, "0.5 ms after the previous waypoint; waypoints must be at "
                                  "least 1 ms apart"),
])
def test_csv_errors_name_the_bad_line(tmp_path, row, line, words):
    with pytest.raises(TraceError, match=rf"line {line}: .*{words}"):
        read_trace_csv(_write(tmp_path, [*GOOD, row]), MASTER)


def test_csv_header_numbers_and_missing_file(tmp_path):
    with pytest.raises(TraceError, match="line 1: header"):
        read_trace_csv(_write(tmp_path, GOOD, header="t,x,y"), MASTER)
    bad = [*GOOD[:1], ["0.5", "abc", 0, 0, 0, 0.03, 0]]
    with pytest.raises(TraceError, match="line 3: not all numbers"):
        read_trace_csv(_write(tmp_path, bad), MASTER)
    with pytest.raises(TraceError, match="line 3: 6 values"):
        read_trace_csv(_write(tmp_path, [GOOD[0], GOOD[1][:6]]), MASTER)
    with pytest.raises(TraceError, match="cannot read"):
        read_trace_csv(tmp_path / "missing.csv", MASTER)
    assert issubclass(TraceError, ValueError)


def test_a_trace_on_the_devices_1_ms_grid_is_taken_and_a_huge_one_refused(tmp_path):
    rows = [[k * 1e-3, *THUMB, *INDEX] for k in range(2000)]  # 1 ms apart, decimal floats
    assert len(read_trace_csv(_write(tmp_path, rows), MASTER).thumb.t) == 2000
    huge = tmp_path / "huge.csv"
    with huge.open("wb") as f:  # sparse: nothing is written
        f.truncate(MAX_TRACE_BYTES + 1)
    with pytest.raises(TraceError, match=r"huge.csv: 16 MiB, larger than the 16 MiB a trace"):
        read_trace_csv(huge, MASTER)


def test_keyframe_errors_name_the_keyframe():
    frames = [Keyframe(0.0, THUMB, INDEX), Keyframe(1.0, THUMB, INDEX),
              Keyframe(0.8, THUMB, INDEX)]
    with pytest.raises(TraceError, match=r"keyframe 2 \(t=0.8\)"):
        trace_from_keyframes(frames, MASTER)
    with pytest.raises(TraceError, match="keyframes: none"):
        trace_from_keyframes([], MASTER)


def test_without_a_trace_the_fingers_hold_the_workspace_centres():
    tr = operator_trace(OperatorConfig(), MASTER)
    assert tr.thumb.at(5.0)[0] == THUMB and tr.index.at(5.0)[0] == INDEX


def test_a_rendered_force_pushes_the_finger_off_its_trace_by_f_over_k():
    op = OperatorConfig(mass_kg=0.02, stiffness_n_per_m=250.0, damping_ns_per_m=4.0)
    node = DeviceNode.from_config("index", MASTER, op)
    f = (0.0, 1.5, -1.0)  # N, on the finger
    for k in range(3000):
        state = node.step(k * 1e-3, {"master/force_index": ForceCommand(f_Nm=list(f), seq=k)})
        state = state["state"]
    offset = np.subtract(state.p_Nm, state.operator_target_Nm)
    assert state.status == "ok" and state.force_enabled
    assert np.allclose(state.f_Nm, f)
    assert np.allclose(offset, np.divide(f, 250.0), atol=2e-5)  # 0.01 mm quantisation


def test_node_step_is_the_driver_api_in_one_kernel():
    """The node's one-kernel step does exactly what enable_force, set_force and tick with the
    trace's FingerLoad do on a driver of its own (watchdog, disable/enable, saturation)."""
    op = OperatorConfig(keyframes=(Keyframe(0.0, THUMB, INDEX),
                                   Keyframe(1.0, (0.03, -0.02, 0.05), (0.03, 0.02, 0.05))))
    node = DeviceNode.from_config("thumb", MASTER, op)
    trace = operator_trace(op, MASTER).thumb
    dev = SimulatedOmega3(MASTER.thumb, p0_Nm=trace.at(0.0)[0])
    dev.open()
    h = 1e-3
    statuses = set()
    for k in range(1500):
        t = k * h
        cmd = None
        if not 700 <= k < 800:  # a gap: the watchdog trips
            cmd = ForceCommand(f_Nm=[12.0 * math.sin(3 * t), 9.0, -14.0 * math.cos(t)],
                               enable=not 1000 <= k < 1100, seq=k + 1, stamp=t)
        state = node.step(t, {"master/force_thumb": cmd})["state"]
        if cmd is not None:
            if cmd.enable != dev.is_force_enabled():
                dev.enable_force(cmd.enable)
            if cmd.enable:
                dev.set_force(cmd.f_Nm)
        p, v = trace.at(t + h)
        dev.tick(h, FingerLoad(op.mass_kg, op.stiffness_n_per_m, op.damping_ns_per_m, p, v))
        assert state.p_Nm == list(dev.get_position()) and state.v_Nm == list(dev.get_velocity())
        assert state.f_Nm == list(dev.get_force()) and state.operator_target_Nm == list(p)
        assert (state.status, state.force_enabled) == (dev.get_status(), dev.is_force_enabled())
        statuses.add(state.status)
    assert statuses == {"ok", "watchdog"}


def test_node_refuses_a_non_finite_force_like_the_driver():
    node = DeviceNode.from_config("index", MASTER, OperatorConfig())
    with pytest.raises(ValueError, match="non-finite"):
        node.step(0.0, {"master/force_index": ForceCommand(f_Nm=[math.nan, 0.0, 0.0], seq=1)})
