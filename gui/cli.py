"""``teleop dashboard``: live (``--session``), replay (``--replay``), or a headless screenshot."""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
from pathlib import Path

from contract.errors import ExitCode, InputError
from teleop_app.paths import output_file

log = logging.getLogger(__name__)

LIVE_NICENESS = 10  # a live dashboard runs at lower CPU priority than the nodes


def add_arguments(parser: argparse.ArgumentParser) -> None:
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument("--session", metavar="NAME", help="watch the live run teleop/NAME/**")
    mode.add_argument("--replay", metavar="RECORDING.mcap", type=Path, help="replay a recording")
    mode.add_argument("--bench", action="store_true",
                      help="time dashboard frames with full histories (p50/p99/max ms)")
    parser.add_argument("--connect", metavar="ENDPOINT", action="append",
                        default=[], help="Zenoh endpoint to connect to, e.g. the "
                                         "launcher's (repeatable)")
    parser.add_argument("--listen", metavar="ENDPOINT", action="append", default=[],
                        help="Zenoh endpoint to listen on (repeatable; default "
                             "tcp/127.0.0.1:0)")
    parser.add_argument("--credentials", metavar="FILE", type=Path,
                        help="with --session: the run's credentials file (0600), to join a "
                             "run as the dashboard user")
    parser.add_argument("--screenshot", metavar="OUT.png", type=Path,
                        help="with --replay: save the window as a PNG and exit")
    parser.add_argument("--at", metavar="SECONDS", type=float,
                        help="with --replay: the replay time shown (default: the end)")
    parser.add_argument("--span", metavar="SECONDS", type=float, default=10.0,
                        help="time window shown (default 10 s)")
    parser.add_argument("--history", metavar="SECONDS", type=float, default=60.0,
                        help="live history kept per stream (default 60 s)")
    parser.add_argument("--max-rate", metavar="HZ", type=float, default=250.0,
                        help="live decimation: samples kept per stream per second (default 250)")
    parser.add_argument("--size", metavar="WxH", default="1800x1100", help="window size")


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise InputError(f"--size {text!r}: expected WIDTHxHEIGHT, e.g. 1800x1100") from None
    if w < 200 or h < 200:
        raise InputError(f"--size {text!r}: width and height must be at least 200")
    return w, h


def _check(args: argparse.Namespace) -> None:
    if (args.screenshot or args.at is not None) and args.replay is None:
        raise InputError("--screenshot and --at need --replay RECORDING.mcap")
    if args.screenshot is not None:
        output_file(args.screenshot, "--screenshot")
    if args.at is not None and args.at < 0:
        raise InputError(f"--at {args.at}: must be >= 0 s")
    for name in ("span", "history", "max_rate"):
        if not getattr(args, name) > 0:
            raise InputError(f"--{name.replace('_', '-')} {getattr(args, name)}: must be > 0")


def main(args: argparse.Namespace) -> int:
    _check(args)
    size = _size(args.size)
    from PySide6 import QtCore

    from gui.report import model_of, qt_app

    app = qt_app()
    if args.bench:
        from gui.framebench import measure_frames

        stats = measure_frames(args.history, args.max_rate, args.span, size=size)
        sys.stdout.write(
            f"dashboard frame (decode+feed+redraw+render, {stats.curves} curves, "
            f"{stats.samples_per_stream} samples/stream, {size[0]}x{size[1]}): "
            f"wall p50 {stats.p50_ms:.1f} ms  p99 {stats.p99_ms:.1f} ms  "
            f"max {stats.max_ms:.1f} ms, "
            f"CPU p50 {stats.cpu_p50_ms:.1f} ms over {stats.frames} frames "
            f"(30 fps budget 33.3 ms)\n")
        return ExitCode.OK

    from gui.model import DataModel
    from gui.window import DashboardWindow

    if args.replay is not None:
        window = DashboardWindow(model_of(args.replay), replay=True, span_s=args.span)
        window.seek(window.model.now if args.at is None else args.at)
    else:
        from gui.sources import ZenohSource
        from teleop_app.bus.credentials import load as load_credentials
        from teleop_app.bus.zenoh_bus import ZenohConfig

        auth = None if args.credentials is None else load_credentials(args.credentials,
                                                                      "dashboard")
        try:
            source = ZenohSource(args.session, connect=args.connect,
                                 listen=args.listen or ZenohConfig.listen,
                                 max_rate_hz=args.max_rate, auth=auth)
        except ValueError as exc:
            raise InputError(f"--session {args.session!r}: {exc}") from None
        model = DataModel(capacity=int(args.history * args.max_rate), max_rate_hz=None)
        window = DashboardWindow(model, source=source, span_s=args.span)
        os.nice(LIVE_NICENESS)  # the run's rate loops come first when the CPU is short
    window.resize(*size)
    if args.screenshot is not None:
        window.setAttribute(QtCore.Qt.WidgetAttribute.WA_DontShowOnScreen, True)
        window.show()
        window.tick()
        app.processEvents()
        path = window.export_png(args.screenshot, whole_window=True)
        window.close()
        log.info("wrote %s", path)
        return ExitCode.OK
    for sig in (signal.SIGTERM, signal.SIGINT):  # the launcher stops us with SIGTERM
        signal.signal(sig, lambda *_: app.quit())  # runs at the next 30 fps timer tick
    window.show()
    code = app.exec()
    window.close()  # closes the Zenoh session
    return ExitCode.OK if code == 0 else ExitCode.FAULT
