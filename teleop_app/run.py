"""``teleop run SCENARIO.toml``: run, record, check the expectations, write the summary.

Writes ``DIR/recording.mcap``, ``DIR/summary.json`` and (unless ``--no-report``)
``DIR/report/*.png``. Exit code: 0 ok, 1 an expectation failed, 2 invalid input, 3 runtime
fault (a node died or went stale; the recording is still finalised and checked); 130 after
Ctrl-C (the run stops cleanly, the partial recording is finalised and checked).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import signal
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

from contract.errors import ExitCode, InputError
from teleop_app.cli_args import add_scenario_arguments
from teleop_app.paths import output_dir
from teleop_app.recording import RECORDING, recording_metadata, versions

if TYPE_CHECKING:
    from teleop_app.scenario import Scenario

log = logging.getLogger(__name__)

SUMMARY = "summary.json"
REPORT_DIR = "report"


class RunOutcome(NamedTuple):
    """What a runner reports back: fault exit code (or 0), message, loop statistics."""

    exit_code: int
    message: str
    loop_stats: list[dict[str, Any]]
    runner: dict[str, Any]


def _as_dicts(stats: Any) -> list[dict[str, Any]]:
    """LoopStats messages (a list, or a mapping node -> stats) as JSON-ready dicts."""
    if isinstance(stats, dict):
        stats = list(stats.values())
    return [{k: v for k, v in s.to_dict().items() if k not in ("type", "v", "seq", "stamp")}
            for s in stats or ()]


def run_lockstep_scenario(scenario: Scenario, out_dir: Path) -> RunOutcome:
    """All nodes in this process on a simulated clock, every message recorded.

    A writer process writes the recording (it starts while the nodes are built); it is
    finalised before this returns, also when the run raises.
    """
    from teleop_app.lockstep import run_lockstep
    from teleop_app.record_writer import OffloadedRecorder
    from teleop_app.system import build_nodes

    interrupted = threading.Event()
    with _sigint_sets(interrupted), OffloadedRecorder(
            out_dir / RECORDING, recording_metadata(scenario, "lockstep")) as recorder:
        nodes = build_nodes(scenario)
        result = run_lockstep(nodes, scenario.scenario.duration_s, scenario.network,
                              scenario.scenario.seed, on_message=recorder.write,
                              stop=interrupted.is_set)
    runner = {"mode": "lockstep", "simulated_s": result.duration_s, "wall_s": result.wall_s,
              "real_time_factor": result.real_time_factor, "published": result.published,
              "dropped": result.dropped}
    stats = [{"node": n.name, "rate_hz": n.rate_hz, "cycles": result.steps.get(n.name, 0)}
             for n in nodes]
    if result.fault is not None:
        return RunOutcome(ExitCode.FAULT, f"fault: {result.fault.describe()}", stats, runner)
    if result.stopped:
        return RunOutcome(ExitCode.INTERRUPTED, f"interrupted at t = {result.duration_s:g} s",
                          stats, runner)
    return RunOutcome(ExitCode.OK, "", stats, runner)


@contextlib.contextmanager
def _sigint_sets(event: threading.Event) -> Iterator[None]:
    """Ctrl-C sets ``event`` (the run then ends cleanly) instead of raising, in the main thread."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, lambda *_: event.set())
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def run_realtime_scenario(scenario: Scenario, out_dir: Path, dashboard: bool) -> RunOutcome:
    """One OS process per node over Zenoh; the recorder process writes the recording."""
    from teleop_app.launcher import run_realtime

    result = run_realtime(scenario.path, list(scenario.overrides), out_dir, dashboard=dashboard)
    runner = {"mode": "realtime", "session": result.session, "wall_s": result.wall_s,
              "process_exit_codes": result.exit_codes}
    return RunOutcome(result.exit_code, result.message, _as_dicts(result.loop_stats), runner)


def render_report(recording: Path, out_dir: Path) -> list[Path]:
    """The dashboard part's report figures; empty (and logged) when that part is absent."""
    try:
        from gui.report import render_report as render
    except ImportError as exc:
        log.warning("report skipped: gui.report is not available (%s)", exc)
        return []
    return list(render(recording, out_dir))


class RunResult(NamedTuple):
    """A finished run: its exit code, the summary written to summary.json, and what the
    expectations were judged on: the recorded streams (None: no readable recording) and the
    slave frame."""

    exit_code: int
    summary: dict[str, Any]
    streams: Any
    frame: Any


def run(scenario_path: Path, overrides: list[str], out_dir: Path, mode: str,
        dashboard: bool = False, report: bool = True) -> tuple[int, dict[str, Any]]:
    """Run one scenario end to end; returns (exit code, summary written to summary.json)."""
    from teleop_app.scenario import load_scenario

    scenario = load_scenario(scenario_path, overrides)
    result = run_scenario(scenario, out_dir, mode, dashboard, report)
    return result.exit_code, result.summary


def run_scenario(scenario: Scenario, out_dir: Path, mode: str, dashboard: bool = False,
                 report: bool = True) -> RunResult:
    """:func:`run` of a loaded scenario, also handing back the streams it judged (a study
    computes its metrics from them instead of reading the recording again)."""
    from teleop_app.expectations import SlaveFrame, evaluate
    from teleop_app.export import load_streams

    if mode == "lockstep" and dashboard:
        raise InputError(f"{scenario.path}: --dashboard: needs the realtime runner")
    out_dir = output_dir(out_dir, "--out")
    outcome = (run_lockstep_scenario(scenario, out_dir) if mode == "lockstep"
               else run_realtime_scenario(scenario, out_dir, dashboard))
    recording = out_dir / RECORDING
    slave = scenario.configs.slave
    frame = SlaveFrame(slave.R_Ns_Nm, slave.motion_scale, slave.rotation_scale)
    try:
        streams = load_streams(recording)
        if not any(streams.values()):
            raise InputError(f"{recording}: the recording holds no messages (the run ended "
                             "before its clock started)")
    except InputError as exc:  # the run left no readable recording: a runtime fault
        why = str(exc) if recording.exists() else (
            f"no recording was made: {recording} does not exist (a process died before the "
            "recorder started)")
        streams, outcome = None, outcome._replace(
            exit_code=ExitCode.FAULT, message=f"{outcome.message} {why}".strip())
    checks = [] if streams is None else evaluate(scenario.expect, streams, frame)
    failed = [c.name for c in checks if not c.passed]
    exit_code = outcome.exit_code or (ExitCode.EXPECTATIONS if failed else ExitCode.OK)
    summary = {
        "scenario": {"path": str(scenario.path), "overrides": list(scenario.overrides),
                     **scenario.as_dict()},
        "versions": versions(),
        "runner": outcome.runner,
        "exit_code": exit_code,
        "message": (outcome.message if outcome.exit_code else None)
        or (f"expectations failed: {', '.join(failed)}" if failed else "ok"),
        "expectations": [c._asdict() for c in checks],
        "loop_stats": outcome.loop_stats,
        "files": {"recording": str(recording) if streams is not None else None},
    }
    write_summary(out_dir, summary)  # before the report, so a report failure loses nothing
    if report and streams is not None:
        summary["files"]["report"] = [str(p) for p in render_report(recording,
                                                                    out_dir / REPORT_DIR)]
        write_summary(out_dir, summary)
    return RunResult(exit_code, summary, streams, frame)


def write_summary(out_dir: Path, summary: dict[str, Any]) -> None:
    (out_dir / SUMMARY).write_text(json.dumps(summary, indent=2, default=str) + "\n")


def format_summary(summary: dict[str, Any], out_dir: Path) -> str:
    """A few lines for the terminal: expectations, loop rates, where the files are."""
    lines = [f"{summary['scenario']['scenario']['name']}: {summary['message']} "
             f"(exit {summary['exit_code']}, {summary['runner']['mode']})"]
    for c in summary["expectations"]:
        unit = f" {c['unit']}" if c["unit"] else ""
        detail = f" ({c['detail']})" if c["detail"] else ""
        lines.append(f"  {'PASS' if c['passed'] else 'FAIL'} {c['name']}: measured "
                     f"{_fmt(c['measured'])}{unit}, limit {_fmt(c['limit'])}{unit}{detail}")
    for s in summary["loop_stats"]:
        line = f"  loop {s['node']}: {s['rate_hz']:g} Hz, {s['cycles']} cycles"
        if "period_err_p99_ms" in s:
            line += (f", period error p99 {s['period_err_p99_ms']:.3f} ms, "
                     f"late {100 * s['late_share']:.2f} %, overruns {s['overruns']}")
        lines.append(line)
        lines += [f"    rejected {n}× {what}" for what, n in s.get("rejected", {}).items()]
    rtf = summary["runner"].get("real_time_factor")
    if rtf:
        lines.append(f"  simulated {summary['runner']['simulated_s']:g} s in "
                     f"{summary['runner']['wall_s']:.2f} s ({rtf:.1f}x real time)")
    files = [f"{out_dir}/{RECORDING}"] if summary["files"]["recording"] else []
    files.append(f"{out_dir}/{SUMMARY}")
    if summary["files"].get("report"):
        files.append(f"{out_dir}/{REPORT_DIR}/")
    lines.append(f"  files: {', '.join(files)}")
    return "\n".join(lines) + "\n"


def _fmt(value: Any) -> str:
    if value is None:
        return "—"
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    return str(value)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_arguments(parser)
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--lockstep", dest="mode", action="store_const", const="lockstep",
                      help="one process, simulated clock, deterministic")
    mode.add_argument("--realtime", dest="mode", action="store_const", const="realtime",
                      help="one process per node over Zenoh (default)")
    parser.set_defaults(mode="realtime")
    parser.add_argument("--out", type=Path, default=None, metavar="DIR",
                        help="output directory (default runs/<scenario name>)")
    parser.add_argument("--dashboard", action="store_true", help="show the live dashboard")
    parser.add_argument("--no-report", dest="report", action="store_false",
                        help="skip the report figures")


def main(args: argparse.Namespace) -> int:
    out_dir = args.out or Path("runs") / args.scenario.stem
    try:
        exit_code, summary = run(args.scenario, args.overrides, out_dir, args.mode,
                                 dashboard=args.dashboard, report=args.report)
    except KeyboardInterrupt:  # outside the run itself (loading, checking, the report)
        sys.stderr.write("teleop run: interrupted\n")
        return ExitCode.INTERRUPTED
    sys.stdout.write(format_summary(summary, out_dir))
    return exit_code
