"""``teleop credentials --out DIR``: a run's credentials made beforehand, for a run whose
nodes start on another host (docs/security.md); ``DIR/credentials`` (0600, DIR 0700)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from contract.errors import InputError
from teleop_app.bus.credentials import FILE_NAME, issue


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, required=True, metavar="DIR",
                        help=f"directory for the file {FILE_NAME} (made 0700 if new)")


def main(args: argparse.Namespace) -> int:
    try:
        path = issue(args.out)
    except FileExistsError:
        raise InputError(f"--out {args.out}: already holds {FILE_NAME}; "
                         "fresh credentials go to a new directory") from None
    except OSError as exc:
        raise InputError(f"--out {args.out}: {exc.strerror or exc}") from None
    sys.stdout.write(f"{path}\n")
    return 0
