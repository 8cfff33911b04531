"""Bench section ``slave``: the slave node's hot paths and its real-time factor, per hand.

For each slave hand (``slave_hand.registry``; the DLR-HIT Hand II and the soft pinch):

- ``physics step``: one 1 kHz period of the hand (:meth:`SlaveHandPlugin.step`: the DLR
  hand's gravity from Pinocchio, compiled impedance law and ``mj_step`` of the 20-joint hand
  with the cube; the pinch's two-phase controller and its MuJoCo step with the tip forces and
  the rolling constraint);
- ``mapping cycle``: one slave mapping cycle of the node (contacts, contact Jacobian, the
  compiled slave mapping, the hand's reference step, feedback and telemetry messages);
- ``node step``: one :meth:`SlaveNode.step` with the mapping at 200 Hz, so its mean is the
  cost of a slave step (physics every step, the mapping every fifth);
- ``ipc``: the IPC (``slave.controller = "ipc"``) on the DLR hand: its physics-rate torque
  computation alone (``IpcController.torque_into``, the compiled kernel of
  mapping/ipc_kernels.py), its per-cycle ``set_goal`` (kinematics, grasp maps, and every
  ``design_period_s`` the damping design) and the hand's physics step under it;
- ``object_stiffness``: the same three cases for the R2 paper's object stiffness controller
  (``slave.controller = "object_stiffness"``: its compiled low level, its object level);
- real-time factor (simulated / wall time, and simulated / CPU time of this process, which is
  what one core gives when the machine is shared) of the whole node with the mapping at 200 Hz
  and (DLR hand) at 1 kHz, driven by a slow master motion: ±2 mm and ±2 mm of opening for the
  DLR hand, ±0.1 rad of twist and ±2 mm of opening for the pinch (target ≥ 10× at 200 Hz).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable

import numpy as np

from contract.messages import ObjectCommand
from mapping.virtual_object import rotvec_onto_x
from slave_hand.config import SlaveConfig
from slave_hand.node import COMMAND_KEY, SlaveNode
from teleop_app.bench import time_call

TARGET_RTF = 10.0
HANDS = ("dlr_hit_ii", "soft_pinch")


def _dlr_command(t: float) -> ObjectCommand:
    s = np.sin(2 * np.pi * 0.5 * t)
    return ObjectCommand(o_m=[0.002 * s, 0.0, 0.1 + 0.002 * s], d_m=0.08 + 0.002 * s)


def _pinch_command(t: float) -> ObjectCommand:
    s = math.sin(2 * math.pi * 0.5 * t)
    seg = np.array([-math.sin(0.1 * s), math.cos(0.1 * s), 0.0])
    return ObjectCommand(o_m=[0.0, 0.0, 0.0], rotvec_m=rotvec_onto_x(seg).tolist(),
                         d_m=0.06 + 0.002 * s)


COMMANDS: dict[str, Callable[[float], ObjectCommand]] = {
    "dlr_hit_ii": _dlr_command, "soft_pinch": _pinch_command}


def _real_time_factor(hand: str, mapping_rate_hz: float, seconds: float) -> tuple[float, float]:
    """(wall-clock, CPU-time) real-time factors; they differ when the machine is shared."""
    node = SlaveNode(SlaveConfig(hand=hand, mapping_rate_hz=mapping_rate_hz))
    n = round(seconds * node.rate_hz)
    commands = [COMMANDS[hand](k / node.rate_hz) for k in range(n)]
    t0, c0 = time.perf_counter(), time.process_time()
    for k, cmd in enumerate(commands):
        node.step(k / node.rate_hz, {COMMAND_KEY: cmd})
    return seconds / (time.perf_counter() - t0), seconds / (time.process_time() - c0)


def _hand(hand: str, n: int, seconds: float) -> dict:
    """The cases and real-time factors of one hand."""
    command = COMMANDS[hand]
    node = SlaveNode(SlaveConfig(hand=hand))
    physics = time_call(node.hand.step, n)
    k = [0]

    def mapping_cycle() -> None:
        k[0] += 1
        node.mapping_cycle(command(k[0] * 5e-3))

    mapping = time_call(mapping_cycle, n // 3 or 1)
    stepped = SlaveNode(SlaveConfig(hand=hand))
    j = [0]

    def node_step() -> None:
        t = j[0] * 1e-3
        stepped.step(t, {COMMAND_KEY: command(t)})
        j[0] += 1

    step = time_call(node_step, n)
    rates = (200.0, 1000.0) if hand == "dlr_hit_ii" else (200.0,)
    rtf = {f_s: _real_time_factor(hand, f_s, seconds) for f_s in rates}
    nc = len(node.fingers)
    return {"cases": [{"name": f"{hand}: physics step 1 kHz", **physics},
                      {"name": f"{hand}: node mapping cycle ({nc} contacts)", **mapping},
                      {"name": f"{hand}: node step, mapping at 200 Hz", **step}],
            "physics": physics, "mapping": mapping, "step": step, "rtf": rtf}


def _torque_controller(name: str, n: int) -> dict:
    """A torque controller's cases on the DLR hand (``slave.controller = name``)."""
    node = SlaveNode(SlaveConfig(controller=name))
    hand = node.hand
    controller, sim = hand.controller, hand.sim
    out = np.zeros(sim.tau_cmd.size)
    torque = time_call(lambda: controller.torque_into(sim, out), n)
    goal = hand.goal()
    set_goal = time_call(lambda: controller.set_goal(goal), n // 3 or 1)
    physics = time_call(hand.step, n)
    return {"cases": [{"name": f"dlr_hit_ii {name}: torque_into 1 kHz", **torque},
                      {"name": f"dlr_hit_ii {name}: set_goal per cycle", **set_goal},
                      {"name": f"dlr_hit_ii {name}: physics step 1 kHz", **physics}],
            "torque": torque, "set_goal": set_goal, "physics": physics}


def run(quick: bool) -> dict:
    n = 300 if quick else 3000
    seconds = 1.0 if quick else 5.0
    hands = {hand: _hand(hand, n, seconds) for hand in HANDS}
    ipc = _torque_controller("ipc", n)
    stiffness = _torque_controller("object_stiffness", n)
    load = os.getloadavg()[0]
    dlr = hands["dlr_hit_ii"]
    rtf_200, cpu_200 = dlr["rtf"][200.0]
    rtf_1k, cpu_1k = dlr["rtf"][1000.0]
    p50 = {f_s: 1e6 / (1e3 * dlr["physics"]["p50_us"] + f_s * dlr["mapping"]["p50_us"])
           for f_s in (200, 1000)}
    notes = [
        f"dlr_hit_ii: real-time factor {rtf_200:.1f}x wall / {cpu_200:.1f}x CPU time with the "
        f"mapping at 200 Hz (target ≥ {TARGET_RTF:.0f}x), {rtf_1k:.1f}x / {cpu_1k:.1f}x at 1 kHz "
        f"(1-min load average {load:.1f} on {os.cpu_count()} CPUs)",
        f"dlr_hit_ii: physics+impedance p50 {dlr['physics']['p50_us']:.0f} µs, mapping cycle "
        f"p50 {dlr['mapping']['p50_us']:.0f} µs: {p50[200]:.1f}x at 200 Hz, {p50[1000]:.1f}x "
        "at 1 kHz from the medians (what an unshared core gives)",
    ]
    notes.append(
        f"dlr_hit_ii ipc: torque_into p50 {ipc['torque']['p50_us']:.1f} µs, physics step "
        f"p50 {ipc['physics']['p50_us']:.0f} µs (joint impedance: "
        f"{dlr['physics']['p50_us']:.0f} µs), set_goal p50 {ipc['set_goal']['p50_us']:.0f} "
        "µs per mapping cycle")
    notes.append(
        f"dlr_hit_ii object_stiffness: torque_into p50 {stiffness['torque']['p50_us']:.1f} µs, "
        f"physics step p50 {stiffness['physics']['p50_us']:.0f} µs, set_goal p50 "
        f"{stiffness['set_goal']['p50_us']:.0f} µs per mapping cycle")
    out: dict = {"cases": [c for h in hands.values() for c in h["cases"]] + ipc["cases"]
                 + stiffness["cases"]}
    out["ipc_torque_p50_us"] = ipc["torque"]["p50_us"]
    out["ipc_set_goal_p50_us"] = ipc["set_goal"]["p50_us"]
    out["object_stiffness_torque_p50_us"] = stiffness["torque"]["p50_us"]
    out["object_stiffness_set_goal_p50_us"] = stiffness["set_goal"]["p50_us"]
    for hand, h in hands.items():
        wall, cpu = h["rtf"][200.0]
        notes.append(
            f"{hand}: slave step {1e3 / cpu:.0f} µs of CPU per simulated ms with the mapping "
            f"at 200 Hz ({h['step']['mean_us']:.0f} µs wall mean per node step; physics "
            f"{h['physics']['p50_us']:.0f} µs p50 every step, mapping cycle "
            f"{h['mapping']['p50_us']:.0f} µs p50 every fifth); node {wall:.1f}x wall / "
            f"{cpu:.1f}x CPU time")
        out[f"slave_step_mean_us_{hand}"] = h["step"]["mean_us"]
        out[f"slave_step_cpu_us_per_ms_{hand}"] = 1e3 / cpu
        out[f"rtf_mapping_200hz_{hand}"] = wall
        out[f"rtf_cpu_mapping_200hz_{hand}"] = cpu
    out.update({
        "rtf_mapping_200hz": rtf_200,
        "rtf_mapping_1khz": rtf_1k,
        "rtf_cpu_mapping_200hz": cpu_200,
        "rtf_cpu_mapping_1khz": cpu_1k,
        "rtf_p50_mapping_200hz": p50[200],
        "rtf_p50_mapping_1khz": p50[1000],
        "target_rtf": TARGET_RTF,
        "simulated_s": seconds,
        "load_average_1min": load,
        "notes": notes,
    })
    return out
