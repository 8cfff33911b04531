"""``teleop sweep SCENARIO --grid KEY=V1,V2 … --out DIR``: a study, one lockstep run per cell.

The cells are the product of the ``--grid`` values (times ``--repeat`` seeds: repeat r runs
with ``scenario.seed`` = the scenario's seed + r), on top of the ``--set`` overrides. Every
cell is validated like ``teleop run --set`` before anything runs (a bad key or value: exit 2
naming the cell). The cells run on a local process pool (``-j``, default: the cores), each in
``DIR/cells/<id>/`` with its ``summary.json`` and its ``row.json`` (or on a Dask cluster,
``--scheduler tcp://HOST:PORT``, whose workers see the same files); the recording is deleted
unless ``--keep-recordings``. ``DIR/results.csv`` holds one row per finished cell (its grid
values, seed, exit code, every ``[expect]`` value and verdict, the tracking, force and
passivity metrics, wall time), rewritten as cells finish; ``--plot x=KEY,y=KEY,metric=COL``
draws a heatmap of a column over two grid keys (``gui.heatmap``). A rerun skips the cells
that have a ``row.json`` (resumable); Ctrl-C stops the pool and keeps the finished cells (exit 130).
Exit 0 when every cell ran (a failed expectation is a result, in its row), 3 when a cell
faulted, 2 for bad input.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import contextlib
import csv
import hashlib
import itertools
import json
import logging
import math
import os
import sys
import time
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any, NamedTuple

from contract.errors import ExitCode, InputError
from teleop_app.cli_args import add_scenario_arguments

log = logging.getLogger(__name__)

RESULTS = "results.csv"
ROW = "row.json"
CELLS = "cells"
#: the columns every row starts with; then the grid keys, the metrics, the expectations
HEAD = ("cell", "seed", "exit_code", "message", "wall_s")
METRICS = ("tracking_rms_mm", "tracking_max_mm", "rendered_force_max_n",
           "fingertip_velocity_rms_m_s", "ledger_margin_min_j")


class Cell(NamedTuple):
    """One run of the study: its grid values and seed, as ``--set`` overrides."""

    values: tuple[tuple[str, str], ...]  # (grid key, value) in grid order
    seed: int

    @property
    def overrides(self) -> list[str]:
        return [*(f"{k}={v}" for k, v in self.values), f"scenario.seed={self.seed}"]

    @property
    def id(self) -> str:
        """Stable over reruns: a hash of the overrides."""
        return hashlib.blake2b(" ".join(self.overrides).encode(), digest_size=6).hexdigest()


def parse_grid(items: Sequence[str]) -> dict[str, list[str]]:
    """``["network.delay_ms=0,50", …]`` -> ``{"network.delay_ms": ["0", "50"], …}``."""
    grid: dict[str, list[str]] = {}
    for item in items:
        key, sep, values = item.partition("=")
        key = key.strip()
        parts = [v.strip() for v in values.split(",")]
        if not sep or not key or not all(parts):
            raise InputError(f"--grid {item!r}: expected TABLE.KEY=V1,V2,… (no empty value)")
        if key in grid:
            raise InputError(f"--grid {key}: given twice")
        if len(set(parts)) != len(parts):
            raise InputError(f"--grid {item!r}: a value is repeated")
        grid[key] = parts
    if not grid:
        raise InputError("--grid: at least one TABLE.KEY=V1,V2,… is needed")
    return grid


def cells_of(grid: dict[str, list[str]], repeat: int, base_seed: int) -> list[Cell]:
    """Every combination of the grid's values, each ``repeat`` times with its own seed."""
    if "scenario.seed" in grid and repeat > 1:
        raise InputError("--repeat: the grid already varies scenario.seed")
    out = []
    for combo in itertools.product(*grid.values()):
        values = tuple(zip(grid, combo, strict=True))
        seeds = ([int(dict(values)["scenario.seed"])] if "scenario.seed" in grid
                 else [base_seed + r for r in range(repeat)])
        out += [Cell(tuple(v for v in values if v[0] != "scenario.seed"), s) for s in seeds]
    return out


def validate(scenario_path: Path, base: Sequence[str], cells: Iterable[Cell]) -> None:
    """Load every cell's scenario (InputError naming the cell, before anything runs)."""
    from teleop_app.scenario import load_scenario

    for cell in cells:
        try:
            load_scenario(scenario_path, [*base, *cell.overrides])
        except InputError as exc:
            raise InputError(f"cell {' '.join(cell.overrides)}: {exc}") from None


def metrics_of(streams: Any, frame: Any) -> dict[str, float]:
    """The tracking, force and passivity numbers of one run, from its recorded streams."""
    from teleop_app.expectations import (
        fingertip_velocity_rms,
        ledger_margins,
        max_rendered_force,
        tracking_error,
    )

    tracking = tracking_error(streams, frame)
    margins = ledger_margins(streams)
    nan = float("nan")
    return {"tracking_rms_mm": nan if tracking is None else 1e3 * tracking.rms_m,
            "tracking_max_mm": nan if tracking is None else 1e3 * tracking.max_m,
            "rendered_force_max_n": max_rendered_force(streams),
            "fingertip_velocity_rms_m_s": fingertip_velocity_rms(streams),
            "ledger_margin_min_j": float(margins.min()) if margins.size else nan}


def run_cell(scenario_path: Path, base: Sequence[str], cell: Cell, cell_dir: Path,
             keep_recording: bool) -> dict[str, Any]:
    """Run one cell in lockstep; its row (also written to ``cell_dir/row.json``)."""
    from teleop_app.recording import RECORDING
    from teleop_app.run import run_scenario
    from teleop_app.scenario import load_scenario

    t0 = time.perf_counter()
    scenario = load_scenario(scenario_path, [*base, *cell.overrides])
    code, summary, streams, frame = run_scenario(scenario, cell_dir, "lockstep", report=False)
    row: dict[str, Any] = {"cell": cell.id, "seed": cell.seed, "exit_code": int(code),
                           "message": summary["message"], **dict(cell.values)}
    if code == ExitCode.INTERRUPTED:  # Ctrl-C reached the worker too: not a finished cell
        return row
    if streams is not None:
        row |= metrics_of(streams, frame)
    for check in summary["expectations"]:
        row[f"expect.{check['name']}"] = check["measured"]
        row[f"expect.{check['name']}.passed"] = check["passed"]
    if not keep_recording:
        (cell_dir / RECORDING).unlink(missing_ok=True)
    row["wall_s"] = round(time.perf_counter() - t0, 3)
    (cell_dir / ROW).write_text(json.dumps(row, default=str) + "\n")
    return row


def write_results(path: Path, grid_keys: Sequence[str], rows: Sequence[dict[str, Any]]) -> None:
    """``results.csv``: the head, the grid keys, the metrics, then every other column."""
    known = [*HEAD, *grid_keys, *METRICS]
    extra = sorted({k for r in rows for k in r} - set(known))
    columns = [*known, *extra]
    tmp = path.with_suffix(".csv.tmp")
    with tmp.open("w", newline="") as f:
        writer = csv.DictWriter(f, columns, restval="")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: _csv_value(v) for k, v in row.items()})
    tmp.replace(path)  # a reader never sees half a file


def _csv_value(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return ""
    return value


class Progress:
    """One line on stderr, rewritten: cells done, skipped, failed, the elapsed time."""

    def __init__(self, total: int, skipped: int) -> None:
        self.total, self.done, self.failed = total, skipped, 0
        self.skipped, self.t0 = skipped, time.perf_counter()

    def step(self, row: dict[str, Any] | None = None) -> None:
        """Count ``row`` (a finished cell) and show the line; None: only show it."""
        if row is not None:
            self.done += 1
            self.failed += row["exit_code"] not in (ExitCode.OK, ExitCode.EXPECTATIONS)
        elapsed = time.perf_counter() - self.t0
        line = (f"sweep: {self.done}/{self.total} cells ({self.skipped} already done, "
                f"{self.failed} faulted), {elapsed:.0f} s")
        # rewritten in place on a terminal, a line each in a log
        sys.stderr.write(f"\r{line}" if sys.stderr.isatty() else f"{line}\n")
        sys.stderr.flush()


@contextlib.contextmanager
def executor(jobs: int | None = None, scheduler: str | None = None
             ) -> Iterator[concurrent.futures.Executor]:
    """Where the cells run: a local process pool of ``jobs`` workers (default: the cores), or
    the Dask cluster at ``scheduler`` (``tcp://HOST:PORT``; the optional ``distributed``);
    left, it cancels the cells not started."""
    if scheduler is None:
        pool = concurrent.futures.ProcessPoolExecutor(max_workers=jobs or os.cpu_count() or 1)
        try:
            yield pool
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
        return
    try:
        import distributed
    except ImportError:
        raise InputError(f"--scheduler {scheduler}: needs Dask's distributed, an optional "
                         "extra: pip install 'teleop[dask]'") from None
    try:
        client = distributed.Client(scheduler, timeout=10)
    except (OSError, TimeoutError) as exc:
        raise InputError(f"--scheduler {scheduler}: no Dask scheduler there ({exc})") from None
    try:
        yield client.get_executor()
    finally:  # Dask's executor has no cancel_futures: closing the client cancels them
        client.close()


def sweep(scenario_path: Path, grid: dict[str, list[str]], out: Path, base: Sequence[str] = (),
          repeat: int = 1, jobs: int | None = None, keep_recordings: bool = False,
          scheduler: str | None = None) -> list[dict[str, Any]]:
    """Run the study; the rows of every finished cell (results.csv holds them too)."""
    from teleop_app.launcher import compile_kernels_once
    from teleop_app.scenario import load_scenario

    base_seed = load_scenario(scenario_path, list(base)).scenario.seed
    cells = cells_of(grid, repeat, base_seed)
    validate(scenario_path, base, cells)
    compile_kernels_once()  # once here, not in every worker at the same time
    rows: dict[str, dict[str, Any]] = {}
    todo = []
    for cell in cells:
        row_file = out / CELLS / cell.id / ROW
        if row_file.is_file():
            rows[cell.id] = json.loads(row_file.read_text())
        else:
            todo.append(cell)
    progress = Progress(len(cells), len(rows))
    progress.step()
    order = {cell.id: i for i, cell in enumerate(cells)}

    def save() -> list[dict[str, Any]]:
        done = sorted(rows.values(), key=lambda r: order[r["cell"]])
        write_results(out / RESULTS, list(grid), done)
        return done

    try:
        with executor(jobs, scheduler) as pool:
            futures = [pool.submit(run_cell, scenario_path, list(base), cell,
                                   out / CELLS / cell.id, keep_recordings) for cell in todo]
            for future in concurrent.futures.as_completed(futures):
                row = future.result()
                if row["exit_code"] == ExitCode.INTERRUPTED:
                    raise KeyboardInterrupt
                rows[row["cell"]] = row
                progress.step(row)
                save()
    except KeyboardInterrupt:
        save()
        raise
    if sys.stderr.isatty():
        sys.stderr.write("\n")
    return save()


def parse_plot(item: str, grid: dict[str, list[str]]) -> tuple[str, str, str]:
    """``"x=network.delay_ms,y=passivity.mode,metric=tracking_rms_mm"`` -> (x, y, metric);
    x and y must be grid keys (the metric is checked against results.csv when drawn)."""
    parts = dict(p.partition("=")[::2] for p in item.split(","))
    if set(parts) != {"x", "y", "metric"} or not all(parts.values()):
        raise InputError(f"--plot {item!r}: expected x=KEY,y=KEY,metric=COLUMN")
    for axis in ("x", "y"):
        if parts[axis] not in grid:
            raise InputError(f"--plot {item!r}: {axis}={parts[axis]} is not a --grid key "
                             f"({', '.join(grid)})")
    return parts["x"], parts["y"], parts["metric"]


def plot_results(out: Path, x: str, y: str, metric: str) -> Path:
    """The heatmap of ``metric`` over ``x`` and ``y`` from ``out/results.csv`` (a PNG)."""
    from gui.heatmap import heatmap_of, render_heatmap

    with (out / RESULTS).open(newline="") as f:
        rows = list(csv.DictReader(f))
    path = out / f"heatmap-{metric}-{y}-{x}.png"
    return render_heatmap(heatmap_of(rows, x, y, metric), x, y, metric, path)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_arguments(parser, set_help="override a key in every cell")
    parser.add_argument("--grid", action="append", default=[], metavar="TABLE.KEY=V1,V2,…",
                        help="a key and its values (repeatable: the cells are the product)")
    parser.add_argument("--repeat", type=int, default=1, metavar="N",
                        help="run every cell N times, seeds scenario.seed + 0..N-1")
    parser.add_argument("-j", "--jobs", type=int, default=None, metavar="N",
                        help="cells run at once (default: the cores)")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR",
                        help="the study's directory (a rerun skips its finished cells)")
    parser.add_argument("--keep-recordings", action="store_true",
                        help="keep each cell's recording.mcap")
    parser.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                        help="run the cells on this Dask cluster instead of local processes "
                             "(optional extra: pip install 'teleop[dask]')")
    parser.add_argument("--plot", action="append", default=[], metavar="x=KEY,y=KEY,metric=COL",
                        help="a heatmap PNG of a results.csv column over two grid keys "
                             "(repeatable; written to DIR/heatmap-<metric>-<y>-<x>.png)")


def main(args: argparse.Namespace) -> int:
    from teleop_app.paths import output_dir

    if args.repeat < 1:
        raise InputError(f"--repeat {args.repeat}: must be >= 1")
    if args.jobs is not None and args.jobs < 1:
        raise InputError(f"--jobs {args.jobs}: must be >= 1")
    if not args.scenario.is_file():
        raise InputError(f"{args.scenario}: no such scenario file")
    grid = parse_grid(args.grid)
    plots = [parse_plot(item, grid) for item in args.plot]
    out = output_dir(args.out, "--out")
    try:
        rows = sweep(args.scenario, grid, out, args.overrides, args.repeat, args.jobs,
                     args.keep_recordings, args.scheduler)
    except KeyboardInterrupt:
        sys.stderr.write(f"teleop sweep: interrupted; the finished cells are in {out}\n")
        return ExitCode.INTERRUPTED
    faulted = [r for r in rows if r["exit_code"] not in (ExitCode.OK, ExitCode.EXPECTATIONS)]
    sys.stdout.write(f"sweep: {len(rows)} cells, {len(faulted)} faulted: {out / RESULTS}\n")
    for x, y, metric in plots:
        sys.stdout.write(f"  {plot_results(out, x, y, metric)}\n")
    return ExitCode.FAULT if faulted else ExitCode.OK
