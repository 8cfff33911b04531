"""``teleop bench``: p50/p99 timings of the hot paths, as a table and as JSON.

Each section is a module ``teleop_app.bench.<name>`` with ``run(quick: bool) -> dict``. A
timed case is a dict with ``"p50_us"``, ``"p99_us"`` and ``"n"`` (extra keys are kept in the
JSON); the table shows every case found either in the list ``result["cases"]`` (named by its
``"name"``) or as a top-level value of ``result`` (named by its key). A section whose results
are not timings (``transparency``) returns ``result["table"] = {"columns": [...], "rows":
[[...], ...]}`` of strings instead, printed as its own table after the timings.
``result["notes"]`` (strings) are printed under the tables. Sections whose module does not
exist yet are skipped with a logged note. Use :func:`time_call` to measure.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import json
import logging
import os
import platform
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

log = logging.getLogger(__name__)

#: Section modules under teleop_app/bench/, run in this order.
SECTIONS = ["mapping", "slave", "devices", "runtime", "sweep", "transparency"]
SCHEMA_VERSION = 1


def time_call(fn: Callable[[], object], n: int, warmup: int = 50) -> dict[str, float | int]:
    """Call ``fn`` ``warmup + n`` times; wall-clock p50/p99/mean of the last ``n`` in µs.

    GC is paused while sampling. ``cpu_p50_us``/``cpu_p99_us`` are the same calls timed with
    this thread's CPU clock: on a shared machine a wall p99 far above the CPU p99 is time the
    process spent descheduled, not time the code needs.
    """
    for _ in range(warmup):
        fn()
    wall = np.empty(n)
    cpu = np.empty(n)
    wall_clock, cpu_clock = time.perf_counter_ns, time.thread_time_ns
    gc_was_enabled = gc.isenabled()
    gc.disable()
    try:
        for i in range(n):
            c0 = cpu_clock()
            t0 = wall_clock()
            fn()
            t1 = wall_clock()
            cpu[i] = cpu_clock() - c0
            wall[i] = t1 - t0
    finally:
        if gc_was_enabled:
            gc.enable()
    return timing_case(wall, cpu)


def timing_case(wall_ns: Sequence[float], cpu_ns: Sequence[float]) -> dict[str, float | int]:
    """The bench case format: wall and thread-CPU percentiles in µs of samples in ns."""
    wall, cpu = np.asarray(wall_ns, float) / 1e3, np.asarray(cpu_ns, float) / 1e3
    return {
        "p50_us": float(np.percentile(wall, 50)),
        "p99_us": float(np.percentile(wall, 99)),
        "mean_us": float(wall.mean()),
        "cpu_p50_us": float(np.percentile(cpu, 50)),
        "cpu_p99_us": float(np.percentile(cpu, 99)),
        "n": int(wall.size),
    }


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", type=Path, metavar="PATH", help="write all results as JSON")
    parser.add_argument(
        "--only",
        action="append",
        metavar="NAME",
        help=f"run only this section (repeatable): {', '.join(SECTIONS)}",
    )
    parser.add_argument("--quick", action="store_true", help="few iterations (smoke test)")


def _load(name: str):
    module_name = f"{__name__}.{name}"
    try:
        return importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name != module_name:
            raise
        return None


def _cases(result: dict[str, Any]):
    """(name, case) for every timed case of one section result (see module doc)."""
    for case in result.get("cases", []):
        yield str(case.get("name", "?")), case
    for key, value in result.items():
        if isinstance(value, dict) and "p50_us" in value:
            yield key, value


def _fmt(value: float | None) -> str:
    return "" if value is None else f"{value:.1f}"


def _aligned(rows: Sequence[Sequence[str]], left: int) -> str:
    """``rows`` (the first the header) in columns; the first ``left`` left-aligned."""
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = []
    for k, r in enumerate(rows):
        cells = [
            c.ljust(w) if i < left else c.rjust(w)
            for i, (c, w) in enumerate(zip(r, widths, strict=True))
        ]
        lines.append("  ".join(cells).rstrip())
        if k == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def format_metrics(section: str, table: dict[str, list]) -> str:
    """A section's own table of metrics (``result["table"]``), titled with its name."""
    rows = [[str(c) for c in table["columns"]], *([str(c) for c in r] for r in table["rows"])]
    return f"{section}:\n" + _aligned(rows, left=1)


def format_table(sections: dict[str, dict[str, Any]]) -> str:
    """A readable table of every timed case of every section, then each section's table of
    metrics (``result["table"]``); the timing table is left out when no section has one."""
    rows = [("section", "case", "p50 µs", "p99 µs", "cpu p50", "cpu p99", "n")]
    for section, result in sections.items():
        for name, case in _cases(result):
            rows.append(
                (
                    section,
                    name,
                    f"{case['p50_us']:.1f}",
                    f"{case['p99_us']:.1f}",
                    _fmt(case.get("cpu_p50_us")),
                    _fmt(case.get("cpu_p99_us")),
                    str(case.get("n", "")),
                )
            )
    parts = [_aligned(rows, left=2)] if len(rows) > 1 or not sections else []
    for section, result in sections.items():
        if isinstance(result.get("table"), dict):
            parts.append(format_metrics(section, result["table"]))
    return "\n\n".join(parts)


def main(args: argparse.Namespace) -> int:
    from contract.errors import InputError

    only = args.only or []
    unknown = sorted(set(only) - set(SECTIONS))
    if unknown:
        raise InputError(f"--only: unknown section(s) {unknown}; known: {SECTIONS}")
    sections: dict[str, dict[str, Any]] = {}
    skipped: list[str] = []
    for name in SECTIONS:
        if only and name not in only:
            continue
        module = _load(name)
        if module is None:
            log.info("bench section %r skipped: teleop_app.bench.%s does not exist", name, name)
            skipped.append(name)
            continue
        log.info("bench section %r", name)
        sections[name] = module.run(quick=bool(args.quick))
    sys.stdout.write(format_table(sections) + "\n")
    if skipped:
        sys.stdout.write(f"skipped (no module yet): {', '.join(skipped)}\n")
    for name, result in sections.items():
        for line in result.get("notes", []):
            sys.stdout.write(f"{name}: {line}\n")
    if args.json is not None:
        report = {
            "schema": SCHEMA_VERSION,
            "quick": bool(args.quick),
            "python": platform.python_version(),
            "numpy": np.__version__,
            "machine": platform.machine(),
            "processor_count": os.cpu_count() or 0,
            "sections": sections,
            "skipped": skipped,
        }
        try:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps(report, indent=2) + "\n")
        except OSError as exc:
            raise InputError(f"--json {args.json}: cannot write: {exc}") from exc
    return 0
