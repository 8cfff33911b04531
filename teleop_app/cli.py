"""The ``teleop`` command line.

Exit codes (a contract, :class:`contract.errors.ExitCode`): 0 ok, 1 expectations failed,
2 invalid input, 3 runtime fault.
Each subcommand lives in its own module and is imported only when used, so ``teleop node …``
processes start quickly.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.metadata
import logging
import sys

from contract.errors import ExitCode, TeleopError, exit_code_of

# subcommand -> (module, help); each module has add_arguments(parser) and main(args) -> int
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "bench": ("teleop_app.bench", "benchmark the hot paths (p50/p99 in µs)"),
    "run": ("teleop_app.run", "run a scenario, record it and check its expectations"),
    "export": ("teleop_app.export", "export a recording as CSV files"),
    "report": ("teleop_app.report", "render the report figures of a recording"),
    "analyze": ("teleop_app.analyze", "grasp analysis of a scenario's initial grasp"),
    "model": ("teleop_app.model_command", "write a scenario's composed MuJoCo model (MJCF)"),
    "dashboard": ("gui.cli", "live or replayed Qt plots of a run; --screenshot for a PNG"),
    "node": ("teleop_app.node_process", "one realtime process of a run (started by teleop run)"),
    "soak": ("teleop_app.soak", "a long realtime hold with a verdict on memory and timing"),
    "sweep": ("teleop_app.sweep", "a study: one lockstep run per cell of a grid of keys"),
    "credentials": ("teleop_app.credentials_command",
                    "credentials for a run whose nodes start on another host"),
}


def _version() -> str:
    try:
        return importlib.metadata.version("teleop")
    except importlib.metadata.PackageNotFoundError:
        return "(not installed)"


EXIT_CODES = "exit codes: " + ", ".join(
    f"{int(code)} {text}" for code, text in (
        (ExitCode.OK, "ok"), (ExitCode.EXPECTATIONS, "an expectation failed"),
        (ExitCode.INPUT, "invalid input (the message names the file, key or option)"),
        (ExitCode.FAULT, "runtime fault"), (ExitCode.INTERRUPTED, "interrupted (Ctrl-C)")))


def _chosen(argv: list[str]) -> str | None:
    """The subcommand ``argv`` names: its first word that is one (None for ``--help``)."""
    return next((a for a in argv if a in SUBCOMMANDS), None)


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The parser; only the subcommand ``argv`` names is imported for its options (so
    ``teleop --help`` imports none and ``teleop node …`` only the node's); without ``argv``
    every subcommand's options (for the docs and tests)."""
    chosen = None if argv is None else _chosen(argv)
    parser = argparse.ArgumentParser(prog="teleop", description=__doc__.splitlines()[0],
                                     epilog=EXIT_CODES)
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more logging")
    parser.add_argument("--version", action="version", version=f"teleop {_version()}")
    # -v after the subcommand too (teleop run S.toml -v)
    verbose = argparse.ArgumentParser(add_help=False)
    verbose.add_argument("-v", "--verbose", action="count", default=argparse.SUPPRESS,
                         help="more logging")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (module, help_text) in SUBCOMMANDS.items():
        p = sub.add_parser(name, help=help_text, parents=[verbose], epilog=EXIT_CODES)
        if argv is None or name == chosen:
            importlib.import_module(module).add_arguments(p)
        p.set_defaults(_module=module)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser(argv)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse exits 2 on bad usage, 0 on --help
        return int(exc.code or 0)
    logging.basicConfig(
        level=logging.WARNING - 10 * args.verbose, format="%(levelname)s %(name)s: %(message)s"
    )
    try:
        return int(importlib.import_module(args._module).main(args))
    except TeleopError as exc:
        sys.stderr.write(f"teleop {args.command}: error: {exc}\n")
        return int(exit_code_of(exc))


if __name__ == "__main__":
    sys.exit(main())
