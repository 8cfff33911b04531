"""``teleop analyze SCENARIO.toml``: grasp analysis of the slave's initial grasp.

Builds the scenario's slave (which takes its grasp of the object), asks its hand for the
held grasp (``SlaveHandPlugin.analysis``: contact points, outward normals, the contact
Jacobian over the actuated joints, the stiffnesses K_c, K_q) and prints what
``mapping.analysis.analyze_grasp`` finds: ranks, dimensions of E and Γ, active/passive
closure spaces and quality metrics. It also prints the master's wall box the grasp gives
(``SlaveNode.walls_for``: for the DLR hand ``mapping.workspace.walls_box_Nm`` with
∂q/∂u = J# Gᵀ[:, :3], the joint limits and the contact Jacobian's conditioning along the path;
for the pinch the fixed box of what it cannot follow), per axis of {N_m} relative to the
start o_m0, in mm.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from contract.errors import ExitCode
from teleop_app.cli_args import add_scenario_arguments


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_arguments(parser)
    parser.add_argument("--json", type=Path, default=None, metavar="PATH",
                        help="also write the analysis as JSON")


def main(args: argparse.Namespace) -> int:
    from mapping.analysis import analyze_grasp
    from teleop_app.scenario import load_scenario
    from teleop_app.system import build_node

    scenario = load_scenario(args.scenario, args.overrides)
    slave = build_node("slave", scenario)
    loose = [f for f in slave.fingers if not slave.contacts[f].touching]
    if loose:
        sys.stderr.write(f"teleop analyze: the settled grasp has no contact for {loose}\n")
        return ExitCode.FAULT
    grasp = slave.hand.analysis()
    analysis = analyze_grasp(grasp.points, grasp.normals, grasp.J, grasp.Kc, grasp.Kq)
    lower_mm, upper_mm = _walls_mm(slave, grasp.points)
    sys.stdout.write(f"{scenario.scenario.name}: {slave.hand.name}: {grasp.description}\n"
                     f"{analysis.format()}\n")
    sys.stdout.write(f"walls in {{N_m}} relative to the start o_m0 ({grasp.walls_rule}):\n")
    for axis, lo, hi in zip("xyz", lower_mm, upper_mm, strict=True):
        sys.stdout.write(f"  {axis}  {lo:+7.1f} .. {hi:+7.1f} mm\n")
    if args.json is not None:
        record = {k: (v.item() if isinstance(v, np.generic) else v)
                  for k, v in analysis._asdict().items()}
        record["hand"] = slave.hand.name
        record["contact_points_Ns"] = grasp.points.tolist()
        record["walls"] = {"frame": "N_m, relative to the start o_m0", "unit": "mm",
                           "lower": lower_mm, "upper": upper_mm, "rule": grasp.walls_rule}
        args.json.write_text(json.dumps(record, indent=2) + "\n")
    return ExitCode.OK


def _walls_mm(slave, points: np.ndarray) -> tuple[list[float], list[float]]:
    """The wall box of the settled grasp relative to o_m0, mm (lower, upper per axis)."""
    from mapping.grasp import grasp_matrix

    J = slave.hand.contact_jacobian(points)
    box = slave.walls_for(np.zeros(3), J, grasp_matrix(points, points.mean(axis=0)), points)
    return (box.lower_Nm * 1e3).tolist(), (box.upper_Nm * 1e3).tolist()
