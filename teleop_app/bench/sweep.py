"""Sweep bench: the same cells of ``teleop sweep`` on one worker and on two.

Cells: ``hold`` for 2 s of simulated time over ``network.delay_ms`` 0, 25, 50, 100, 200 and
400 (``quick``: 0 and 50), each a lockstep run with its MCAP writer process, on a fresh
process pool of 1 and then of 2 workers (the kernels compiled before either). The speedup is
the 1-worker wall time over the 2-worker one; each lockstep run already keeps a second
process (its recording's writer) partly busy, so two workers on two cores cannot reach 2x.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "hold.toml"
DELAYS_MS = ("0", "25", "50", "100", "200", "400")
BASE = ["scenario.duration_s=2"]


def run(quick: bool) -> dict[str, Any]:
    from teleop_app.launcher import compile_kernels_once
    from teleop_app.sweep import sweep

    compile_kernels_once()
    grid = {"network.delay_ms": list(DELAYS_MS[:2] if quick else DELAYS_MS)}
    walls = {}
    for jobs in (1, 2):
        with tempfile.TemporaryDirectory(prefix="teleop-bench-sweep-") as out:
            t0 = time.perf_counter()
            rows = sweep(SCENARIO, grid, Path(out), BASE, jobs=jobs)
            walls[jobs] = time.perf_counter() - t0
        if len(rows) != len(grid["network.delay_ms"]):
            raise RuntimeError(f"sweep bench: {len(rows)} rows for "
                               f"{len(grid['network.delay_ms'])} cells")
    speedup = walls[1] / walls[2]
    n = len(grid["network.delay_ms"])
    return {
        "workers_1_s": walls[1], "workers_2_s": walls[2], "speedup": speedup, "cells": n,
        "table": {"columns": ["workers", "cells", "wall s", "speedup"],
                  "rows": [["1", str(n), f"{walls[1]:.1f}", "1.00"],
                           ["2", str(n), f"{walls[2]:.1f}", f"{speedup:.2f}"]]},
        "notes": [f"{n} cells of hold (2 s each): 2 workers {speedup:.2f}x faster "
                  "than 1 (target 1.7x on 2 cores)"],
    }
