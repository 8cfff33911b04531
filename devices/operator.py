"""Scripted operator: a target trace per fingertip plus a finger impedance (docs/hardware.md).

The fingertip (mass m_f) sits in the thimble and is pulled toward its trace point p_t by a
spring-damper (k, c), so the force the device renders really pushes the finger off its trace
(the coupling is integrated with the device, devices/omega3.py). The trace passes through
waypoints — keyframes, or the rows of a CSV with columns ``t, thumb_x, thumb_y, thumb_z,
index_x, index_y, index_z`` (m, {N_m}) — with minimum-jerk interpolation between consecutive
waypoints, p(s) = p0 + (p1 − p0)(10 s³ − 15 s⁴ + 6 s⁵), s = (t − t0)/(t1 − t0), so the finger
is at rest at every waypoint and each segment is straight (it stays inside the convex
workspace). Before the first waypoint the trace holds the first, after the last the last.

Validation (t ≥ 0 and strictly increasing, finite, each fingertip inside its device's
workspace, fingertips ≥ 1 mm apart) raises :class:`TraceError` naming the row or keyframe.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np

from contract.errors import TraceError
from devices.config import FINGERS, TRACE_COLUMNS, Keyframe, MasterConfig, OperatorConfig
from devices.omega3 import TARGET, Vec3, kernel_array
from devices.sdk import Pose, in_workspace
from mapping.jit import njit, warms
from mapping.layout import layout

#: Fingertips closer than this are rejected (the virtual object needs an axis).
MIN_SEPARATION_M = 1e-3
#: Waypoints closer in time than this say nothing the 1 kHz devices could follow; the limit
#: also bounds a trace's size by its duration (1000 waypoints per simulated second)
MIN_WAYPOINT_DT_S = 1e-3
#: A trace file larger than this is refused before it is read (about 2.5·10⁵ rows of 7
#: numbers at full float precision: 4 min at the densest rate, read in a few seconds)
MAX_TRACE_BYTES = 16 * 2**20
#: One waypoint of a trace as min_jerk_into reads it: the time and the fingertip target.
WAYPOINT = layout("WAYPOINT", t=1, p=3)


@njit(cache=True)
def min_jerk_into(waypoints: np.ndarray, t: float, out: np.ndarray, at: int) -> None:
    """Trace point (m) and velocity (m/s) at time t into out[at:at + TARGET.SIZE] (TARGET).

    waypoints: WAYPOINT rows (t_i, p_i) one after the other.
    p(s) = p0 + (p1 − p0)(10 s³ − 15 s⁴ + 6 s⁵) on the segment around t, holding the
    first/last waypoint before/after them.
    """
    row = WAYPOINT.SIZE
    n = waypoints.shape[0] // row
    i, hi = 0, n  # bisect right: the waypoints before i have t_i <= t
    while i < hi:
        mid = (i + hi) // 2
        if t < waypoints[row * mid + WAYPOINT.t]:
            hi = mid
        else:
            i = mid + 1
    p, v = at + TARGET.p, at + TARGET.v
    if i == 0 or i == n:
        j = WAYPOINT.p if i == 0 else row * (n - 1) + WAYPOINT.p
        for c in range(3):
            out[p + c] = waypoints[j + c]
            out[v + c] = 0.0
        return
    w0, w1 = row * (i - 1), row * i
    t0 = waypoints[w0 + WAYPOINT.t]
    dur = waypoints[w1 + WAYPOINT.t] - t0
    s = (t - t0) / dur
    s2 = s * s
    shape = s2 * s * (10.0 + s * (-15.0 + 6.0 * s))
    rate = s2 * (30.0 + s * (-60.0 + 30.0 * s)) / dur
    for c in range(3):
        a = waypoints[w0 + WAYPOINT.p + c]
        d = waypoints[w1 + WAYPOINT.p + c] - a
        out[p + c] = a + shape * d
        out[v + c] = rate * d


class FingerTrace:
    """Minimum-jerk path through the waypoints (t_i, p_i) of one fingertip, {N_m}."""

    def __init__(self, t: Sequence[float], p: Sequence[Vec3]) -> None:
        if len(t) == 0 or len(t) != len(p):
            raise TraceError("a trace needs at least one waypoint and one point per time")
        self.t = [float(x) for x in t]
        self.p = [tuple(float(c) for c in q) for q in p]
        #: The WAYPOINT rows one after the other, as min_jerk_into takes them.
        rows = np.empty((len(self.t), WAYPOINT.SIZE))
        rows[:, WAYPOINT.t] = self.t
        rows[:, WAYPOINT.slices.p] = self.p
        self.waypoints = kernel_array(rows.ravel())
        self._out = kernel_array(np.empty(TARGET.SIZE))

    def at(self, t: float) -> tuple[Vec3, Vec3]:
        """Target position (m) and velocity (m/s) at time t."""
        min_jerk_into(self.waypoints, float(t), self._out, 0)
        o = self._out.tolist()
        return tuple(o[TARGET.slices.p]), tuple(o[TARGET.slices.v])


class ScriptedTrace(NamedTuple):
    """The two fingertip traces of the scripted operator."""

    thumb: FingerTrace
    index: FingerTrace


def trace_from_waypoints(t: Sequence[float], thumb: Sequence[Vec3], index: Sequence[Vec3],
                         labels: Sequence[str], master: MasterConfig) -> ScriptedTrace:
    """Validate waypoints (``labels[i]`` names waypoint i in errors) and build the traces."""
    poses = {n: Pose.from_rotvec(master.device(n).base_rotvec_Nm, master.device(n).base_p_Nm)
             for n in FINGERS}
    prev = -math.inf
    for i, label in enumerate(labels):
        values = (t[i], *thumb[i], *index[i])
        if len(values) != 7 or not all(math.isfinite(v) for v in values):
            raise TraceError(f"{label}: needs a finite t and finite 3-vectors thumb, index")
        if t[i] < 0.0 or t[i] <= prev:
            raise TraceError(f"{label}: t = {t[i]:g} s must be >= 0 and after the previous "
                             f"waypoint ({prev:g} s)")
        if t[i] - prev < MIN_WAYPOINT_DT_S - 1e-9:  # (a 1 ms grid in decimal is not exact)
            raise TraceError(f"{label}: t = {t[i]:g} s is {1e3 * (t[i] - prev):.3g} ms after "
                             f"the previous waypoint; waypoints must be at least "
                             f"{1e3 * MIN_WAYPOINT_DT_S:g} ms apart (at most "
                             f"{1 / MIN_WAYPOINT_DT_S:g} per simulated second: the devices "
                             "sample at 1 kHz)")
        prev = t[i]
        for name, p in (("thumb", thumb[i]), ("index", index[i])):
            if not in_workspace(master.device(name), poses[name].point_to_D(tuple(p))):
                raise TraceError(f"{label}: {name} target {tuple(p)} m is outside the {name} "
                                 "device's workspace")
        if math.dist(thumb[i], index[i]) < MIN_SEPARATION_M:
            raise TraceError(f"{label}: thumb and index closer than {MIN_SEPARATION_M * 1e3:g}"
                             " mm")
    return ScriptedTrace(FingerTrace(t, thumb), FingerTrace(t, index))


def trace_from_keyframes(keyframes: Sequence[Keyframe], master: MasterConfig) -> ScriptedTrace:
    """Trace through keyframes; errors name ``keyframe i (t=…)``."""
    if not keyframes:
        raise TraceError("keyframes: none given")
    return trace_from_waypoints(
        [k.t for k in keyframes], [k.thumb for k in keyframes], [k.index for k in keyframes],
        [f"keyframe {i} (t={k.t:g})" for i, k in enumerate(keyframes)], master)


def read_trace_csv(path: Path | str, master: MasterConfig) -> ScriptedTrace:
    """Trace from a CSV with header :data:`TRACE_COLUMNS`; errors name ``<path> line N``."""
    path = Path(path)
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise TraceError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if size > MAX_TRACE_BYTES:
        raise TraceError(f"{path}: {size / 2**20:.0f} MiB, larger than the "
                         f"{MAX_TRACE_BYTES / 2**20:g} MiB a trace may be")
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise TraceError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if not rows or tuple(c.strip() for c in rows[0]) != TRACE_COLUMNS:
        raise TraceError(f"{path} line 1: header must be {','.join(TRACE_COLUMNS)}")
    t, thumb, index, labels = [], [], [], []
    for line, row in enumerate(rows[1:], start=2):
        if not row:
            continue
        label = f"{path} line {line}"
        try:
            v = [float(c) for c in row]
        except ValueError:
            raise TraceError(f"{label}: not all numbers: {row}") from None
        if len(v) != len(TRACE_COLUMNS):
            raise TraceError(f"{label}: {len(v)} values, expected {len(TRACE_COLUMNS)}")
        t.append(v[0])
        thumb.append((v[1], v[2], v[3]))
        index.append((v[4], v[5], v[6]))
        labels.append(label)
    if not t:
        raise TraceError(f"{path}: no samples after the header")
    return trace_from_waypoints(t, thumb, index, labels, master)


def operator_trace(op: OperatorConfig, master: MasterConfig) -> ScriptedTrace:
    """The configured trace: CSV, keyframes, or holding still at the workspace centres."""
    if op.trace is not None:
        return read_trace_csv(op.trace, master)
    if op.keyframes is not None:
        return trace_from_keyframes(op.keyframes, master)
    return trace_from_keyframes(
        [Keyframe(0.0, master.thumb.base_p_Nm, master.index.base_p_Nm)], master)


class ScriptedOperator:
    """One fingertip: its trace and impedance; the load on the thimble at t is
    FingerLoad(*impedance, *trace.at(t))."""

    def __init__(self, trace: FingerTrace, cfg: OperatorConfig) -> None:
        self.trace = trace
        self.impedance = (cfg.mass_kg, cfg.stiffness_n_per_m, cfg.damping_ns_per_m)


@warms
def _warm_up() -> None:
    """min_jerk_into once, on a scratch trace of two waypoints."""
    FingerTrace([0.0, 1.0], [(0.0, 0.0, 0.0), (0.0, 0.0, 0.01)]).at(0.5)
