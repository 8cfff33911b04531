"""Transparency bench: what the cube did and what the operator felt, per passivity mode, delay
and operator motion (``teleop_app.transparency`` runs each cell in lockstep with the real nodes).

Grid: passivity mode {tanks, tdpa, off} × one-way delay {0, 25, 100, 400} ms × motion
{translate 12 mm along x_m, tilt 12° about x_m, twist 12° about z_m, squeeze: the opening
closes by 8 mm with internal forces on}; every motion goes there (minimum-jerk, peak fingertip
speed 10 mm/s), holds 2.5 s, comes back and rests 3 s. ``quick`` runs ``tanks`` at 0 and 100 ms
only (all four motions). The environment variable ``TELEOP_BENCH_TRANSPARENCY`` narrows the
grid to ``MODES:DELAYS:MOTIONS[:CONTROLLERS]``, each a comma list, an empty part keeping the
default (``tanks:0:squeeze`` is one cell; ``tanks:0::object_mapping,ipc,object_stiffness``
runs the four motions through each slave controller, ``slave.controller``, whose default is
``object_mapping`` alone); the 0 ms run of every controller, mode and motion is always run,
since it is the force reference. ``TELEOP_BENCH_JOBS`` sets the worker processes (default: up to
2; the runs are deterministic, so the numbers do not depend on it).

Each cell (``"cells"`` in the JSON; lengths mm, angles deg, times s):

- ``tracking_rms_mm`` / ``tracking_max_mm``: ‖Δp_cube − s R_Ns_Nm Δo_m‖ from the start of the
  move to the end of the run; ``lag_max_mm`` the same during the motion, each sample also
  allowed to match the target one round trip earlier;
- ``return_mm`` / ``return_deg``: position and rotation error 1 s after the operator is back;
- ``rotation_error_max_deg``: cube rotation against the thimble segment's, over the run;
- ``grip_variation``: max |f_int / f_int(start) − 1| of the slave's internal force during the
  motion (a squeeze changes it on purpose);
- ``force_error``: ``teleop_app.transparency.force_error`` against the 0 ms run of the same
  mode and motion: squeeze, the relative error of the master's rendered internal-force sum
  averaged over the last second of the hold; the other motions, ‖S − S_ref‖ / ‖S_ref‖ of the
  mean per-axis sums S = Σ|f| of the two rendered forces from the start of the move to the
  end of the run;
- ``settle_s``: from the operator stopping until the position error stays below 1 mm (null
  and ``settled`` false when it is still above at the end of the run);
- ``held``: the cube stayed in the hand; ``cpu_s``: the CPU time of the cell (its process
  has loaded the kernels before); ``fault``: why the run stopped, if a node faulted (then
  every metric is null and the table shows "fault").
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from typing import Any, NamedTuple

MODES = ("tanks", "tdpa", "off")
CONTROLLERS = ("object_mapping",)
DELAYS_MS = (0.0, 25.0, 100.0, 400.0)
MOTIONS = ("translate", "tilt", "twist", "squeeze")
QUICK_MODES, QUICK_DELAYS_MS = ("tanks",), (0.0, 100.0)
GRID_ENV, JOBS_ENV = "TELEOP_BENCH_TRANSPARENCY", "TELEOP_BENCH_JOBS"
HOLD_S, REST_S, ANGLE_DEG = 2.5, 3.0, 12.0

#: The table printed under the timings: (JSON key, column header, format).
COLUMNS = (
    ("controller", "controller", "{}"),
    ("mode", "mode", "{}"),
    ("delay_ms", "delay ms", "{:g}"),
    ("motion", "motion", "{}"),
    ("tracking_rms_mm", "rms mm", "{:.2f}"),
    ("tracking_max_mm", "max mm", "{:.2f}"),
    ("lag_max_mm", "lag mm", "{:.2f}"),
    ("return_mm", "ret mm", "{:.2f}"),
    ("return_deg", "ret °", "{:.2f}"),
    ("rotation_error_max_deg", "rot °", "{:.2f}"),
    ("grip_variation", "grip", "{:.3f}"),
    ("force_error", "F err", "{:.3f}"),
    ("settle_s", "settle s", "{:.2f}"),
    ("held", "held", "{}"),
)
#: The measured values of a cell (None when its run faulted).
METRICS = ("tracking_rms_mm", "tracking_max_mm", "lag_max_mm", "return_mm", "return_deg",
           "rotation_error_max_deg", "turn_deg", "target_turn_deg", "grip_variation",
           "force_error", "rendered_sum_Nm", "rendered_internal_n", "f_int_start_n",
           "settle_s")


def motion(name: str) -> Any:
    """The bench's operator motion ``name`` (one of :data:`MOTIONS`)."""
    from teleop_app.transparency import Motion

    angle = math.radians(ANGLE_DEG)
    kinds = {
        "translate": {"translation_m": (0.012, 0.0, 0.0)},
        "tilt": {"rotation_rad": (angle, 0.0, 0.0)},
        "twist": {"rotation_rad": (0.0, 0.0, angle)},
        "squeeze": {"squeeze_m": 0.008},
    }
    return Motion(name, hold_s=HOLD_S, rest_s=REST_S, **kinds[name])


class Grid(NamedTuple):
    """The cells of one run: every controller × mode × delay (ms) × motion."""

    modes: tuple[str, ...]
    delays_ms: tuple[float, ...]
    motions: tuple[str, ...]
    controllers: tuple[str, ...] = CONTROLLERS


def grid(quick: bool) -> Grid:
    """The full or quick grid, narrowed by ``TELEOP_BENCH_TRANSPARENCY``; 0 ms is always in
    the delays."""
    from contract.errors import InputError
    from slave_hand.controllers import CONTROLLERS as KNOWN_CONTROLLERS

    modes, delays, motions = (QUICK_MODES, QUICK_DELAYS_MS, MOTIONS) if quick else (
        MODES, DELAYS_MS, MOTIONS)
    controllers = CONTROLLERS
    spec = os.environ.get(GRID_ENV, "").strip()
    if spec:
        parts = spec.split(":")
        if len(parts) not in (3, 4):
            raise InputError(f"{GRID_ENV}={spec!r}: expected MODES:DELAYS:MOTIONS[:CONTROLLERS]")
        picked = [tuple(x.strip() for x in p.split(",") if x.strip()) for p in parts]
        picked += [()] * (4 - len(picked))
        for given, known, what in ((picked[0], MODES, "mode"), (picked[2], MOTIONS, "motion"),
                                   (picked[3], tuple(KNOWN_CONTROLLERS), "controller")):
            unknown = sorted(set(given) - set(known))
            if unknown:
                raise InputError(f"{GRID_ENV}: unknown {what}(s) {unknown}; known: {known}")
        try:
            picked_delays = tuple(float(x) for x in picked[1])
        except ValueError:
            raise InputError(f"{GRID_ENV}: delays must be numbers (ms): {parts[1]!r}") from None
        if any(not (math.isfinite(d) and d >= 0) for d in picked_delays):
            raise InputError(f"{GRID_ENV}: delays must be finite and ≥ 0 ms: {parts[1]!r}")
        modes = picked[0] or modes
        delays = picked_delays or delays
        motions = picked[2] or motions
        controllers = picked[3] or controllers
    return Grid(modes, tuple(sorted({0.0, *delays})), motions, controllers)


def _warm() -> None:
    """Load (or, after an edit, compile) every kernel before a cell's CPU time is taken."""
    from mapping.jit import warm_up_all

    warm_up_all()


def _cell(controller: str, mode: str, delay_ms: float,
          motion_name: str) -> tuple[Any, float, str | None]:
    """One run, its streams dropped (they are large); with its CPU time in s, and the fault
    that stopped it (the result is then None)."""
    from teleop_app.transparency import run_motion

    c0 = time.process_time()
    try:
        result = run_motion(motion(motion_name), mode, delay_ms,
                            [f"slave.controller={controller}"])._replace(streams=None)
        fault = None
    except RuntimeError as exc:  # the run faulted (a node died or went stale)
        result, fault = None, str(exc)
    return result, time.process_time() - c0, fault


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def cell_row(mode: str, delay_ms: float, motion_name: str, result: Any, cpu_s: float,
             fault: str | None = None, controller: str = "object_mapping") -> dict[str, Any]:
    """The JSON cell of one :class:`~teleop_app.transparency.Transparency` result (its
    ``force_error`` already filled in); every metric None when the run faulted."""
    key = {"controller": controller, "mode": mode, "delay_ms": delay_ms, "motion": motion_name}
    if result is None:
        return {**key, **dict.fromkeys(METRICS), "settled": False, "held": False,
                "cpu_s": cpu_s, "fault": fault}
    return {
        **key,
        "tracking_rms_mm": 1e3 * result.tracking_rms_m,
        "tracking_max_mm": 1e3 * result.tracking_max_m,
        "lag_max_mm": 1e3 * result.lag_max_m,
        "return_mm": 1e3 * result.return_m,
        "return_deg": math.degrees(result.return_rad),
        "rotation_error_max_deg": math.degrees(result.rotation_error_max_rad),
        "turn_deg": math.degrees(result.turn_rad),
        "target_turn_deg": math.degrees(result.target_turn_rad),
        "grip_variation": _finite(result.grip_variation),
        "force_error": _finite(result.force_error),
        "rendered_sum_Nm": list(result.rendered_sum_Nm),
        "rendered_internal_n": _finite(result.rendered_internal_n),
        "f_int_start_n": result.f_int_start_n,
        "settle_s": _finite(result.settle_s),
        "settled": math.isfinite(result.settle_s),
        "held": result.held,
        "cpu_s": cpu_s,
        "fault": None,
    }


def _jobs(n_cells: int) -> int:
    from contract.errors import InputError

    text = os.environ.get(JOBS_ENV, "").strip()
    if text:
        try:
            jobs = int(text)
        except ValueError:
            raise InputError(f"{JOBS_ENV}={text!r}: expected a whole number") from None
        if jobs < 1:
            raise InputError(f"{JOBS_ENV}={text!r}: expected at least 1")
    else:
        jobs = min(2, os.cpu_count() or 1)
    return max(1, min(jobs, n_cells))


def run_cells(keys: Sequence[tuple[str, str, float, str]],
              jobs: int) -> list[tuple[Any, float, str | None]]:
    """:func:`_cell` of every (controller, mode, delay, motion), in ``jobs`` spawned processes
    (> 1).

    The kernels are loaded here first, so after a kernel edit this process compiles them
    once and the workers load them, instead of every worker compiling them at once."""
    _warm()
    if jobs <= 1:
        return [_cell(*k) for k in keys]
    with ProcessPoolExecutor(jobs, mp_context=get_context("spawn"), initializer=_warm) as pool:
        return list(pool.map(_cell, *zip(*keys, strict=True)))


def run(quick: bool) -> dict[str, Any]:
    """Every cell of the grid (see the module doc), as JSON cells and a printed table."""
    from teleop_app.transparency import with_force_error

    modes, delays, motions, controllers = grid(quick)
    keys = [(c, mode, d, m) for c in controllers for mode in modes for m in motions
            for d in delays]
    jobs = _jobs(len(keys))
    t0 = time.perf_counter()
    results = dict(zip(keys, run_cells(keys, jobs), strict=True))
    wall_s = time.perf_counter() - t0
    cells = []
    for c, mode, d, m in sorted(keys, key=lambda k: (
            controllers.index(k[0]), modes.index(k[1]), k[2], motions.index(k[3]))):
        result, cpu_s, fault = results[(c, mode, d, m)]
        reference = results[(c, mode, 0.0, m)][0]
        if result is not None and reference is not None:
            result = with_force_error(result, reference)
        cells.append(cell_row(mode, d, m, result, cpu_s, fault, c))
    cpu = [c["cpu_s"] for c in cells]
    return {
        "grid": {"modes": list(modes), "delays_ms": list(delays), "motions": {
            m: motion(m)._asdict() for m in motions}, "controllers": list(controllers)},
        "cells": cells,
        "wall_s": wall_s,
        "jobs": jobs,
        "table": metrics_table(cells),
        "notes": [
            f"{len(cells)} cells in {wall_s:.0f} s wall ({jobs} processes), CPU per cell "
            f"{min(cpu):.1f}–{max(cpu):.1f} s",
            "force error against the 0 ms run of the same mode and motion: squeeze, the "
            "rendered internal-force sum over the last 1 s of the hold; else the mean "
            "per-axis rendered Σ|f|; settle: '—' = not below 1 mm by the end of the run",
        ],
    }


def metrics_table(cells: Iterable[dict[str, Any]]) -> dict[str, list]:
    """``{"columns": [...], "rows": [[...], ...]}`` of the cells as formatted strings (the
    bench prints a section's ``"table"`` under the timings)."""
    rows = []
    for c in cells:
        row = ["—" if c[key] is None else fmt.format(c[key]) for key, _, fmt in COLUMNS]
        if c.get("fault"):
            row[-1] = "fault"
        rows.append(row)
    return {"columns": [header for _, header, _ in COLUMNS], "rows": rows}
