"""``teleop model SCENARIO --out scene.xml``: the scenario's composed MuJoCo model as one MJCF
file, the hand with the object as the scenario places it (the cube is added at load time, so
no shipped file has it); MuJoCo's own viewer opens it: ``python -m mujoco.viewer --mjcf
scene.xml``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from teleop_app.cli_args import add_scenario_arguments


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_arguments(parser)
    parser.add_argument("--out", type=Path, required=True, metavar="FILE",
                        help="the MJCF file to write")


def main(args: argparse.Namespace) -> int:
    from slave_hand.registry import scene_xml
    from teleop_app.paths import output_file
    from teleop_app.scenario import load_scenario

    scenario = load_scenario(args.scenario, args.overrides)
    out = output_file(args.out, "--out")
    out.write_text(scene_xml(scenario.configs.slave))
    sys.stdout.write(f"{out}\n")
    return 0
