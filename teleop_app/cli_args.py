"""Command-line arguments several subcommands share (``run``, ``analyze``, ``model``,
``sweep``): the scenario file and its ``--set`` overrides."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_scenario_arguments(parser: argparse.ArgumentParser,
                           set_help: str = "override one scenario key (repeatable)") -> None:
    """``SCENARIO`` (``args.scenario``) and ``--set TABLE.KEY=VALUE`` (``args.overrides``)."""
    parser.add_argument("scenario", type=Path, help="scenario TOML file")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="TABLE.KEY=VALUE", help=set_help)
