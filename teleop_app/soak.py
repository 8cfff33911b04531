"""``teleop soak [--minutes 30]``: a long realtime run of ``hold`` with a verdict.

Every minute (a tenth of the run when it is shorter than 10 min) the resident memory
(VmRSS) of each process of the run is sampled; after the run the loop statistics the nodes
published once a second (whole-run statistics) are read back from the recording at the end
of each minute (the period-error p99 and late share since the start, the overruns of that
minute), and the recorder's receipt lag (log time − stamp of the thumb samples) per minute.
The verdict passes when the run ended without a fault, every process's memory grew by less
than ``MAX_GROWTH_MB_PER_MIN`` over the second half of the run, every sample the thumb device
published is in the recording, and the recorder's lag p99 stayed below ``MAX_LAG_S`` after
the first ``SETTLE_S``, as did its backlog (how long a received message waited to be written,
from the recording's ``recorder`` metadata), and the recorder refused nothing. Writes
``DIR/soak.json``; exit 0 when it passes, 1 when it does not.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from contract.errors import ExitCode, InputError
from contract.streams import STEPPING_ROLES, state_key, stats_key

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "hold.toml"
MAX_GROWTH_MB_PER_MIN = 1.0
MAX_LAG_S = 1.0
SETTLE_S = 10.0  # the start's own transient (every process catching up) is not judged
SAMPLE_S = 60.0
THUMB_STATE = state_key("thumb")


def _rss_mb(pid: int) -> float | None:
    try:
        with open(f"/proc/{pid}/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        return None
    return None


def _per_minute(recording: Path) -> dict[str, Any]:
    """Loop statistics and the recorder's lag per minute of run time, from the recording."""
    from teleop_app.recording import read_recording

    loops: dict[str, dict[int, list]] = defaultdict(lambda: defaultdict(list))
    lag: dict[int, list[float]] = defaultdict(list)
    seqs: list[int] = []
    keys = {stats_key(r): r for r in STEPPING_ROLES}
    for key, msg, t in read_recording(recording):
        if key in keys:
            loops[keys[key]][int(msg.stamp // 60)].append(msg)
        elif key == THUMB_STATE:
            if msg.stamp >= SETTLE_S:
                lag[int(msg.stamp // 60)].append(t - msg.stamp)
            seqs.append(msg.seq)
    table = {}
    for role, minutes in loops.items():
        rows, before = [], 0
        for m, window in sorted(minutes.items()):
            last = window[-1]  # whole-run statistics at the end of the minute
            rows.append({"minute": m, "period_err_p99_ms": last.period_err_p99_ms,
                         "late_share": last.late_share, "overruns": last.overruns - before})
            before = last.overruns
        table[role] = rows
    lags = [{"minute": m, "median_s": float(np.median(v)), "p99_s": float(np.percentile(v, 99)),
             "max_s": float(np.max(v))} for m, v in sorted(lag.items()) if v]
    missing = int(max(seqs) - min(seqs) + 1 - len(set(seqs))) if seqs else -1
    return {"loops": table, "recorder_lag": lags, "thumb_samples_missing": missing}


def _growth_mb_per_min(samples: list[dict[str, Any]]) -> dict[str, float]:
    """Each process's memory growth (MB/min) from its first to its last sample."""
    growth = {}
    for role in {r for s in samples for r in s if r != "t_s"}:
        points = [(s["t_s"], s[role]) for s in samples if s.get(role) is not None]
        if len(points) >= 2:
            (ta, a), (tb, b) = points[0], points[-1]
            growth[role] = 60.0 * (b - a) / max(tb - ta, 1e-9)
    return growth


def soak(minutes: float, out_dir: Path) -> dict[str, Any]:
    """Run ``hold`` for ``minutes`` in realtime and judge it (module doc)."""
    from teleop_app.launcher import run_realtime
    from teleop_app.recording import read_recorder_stats

    memory: list[dict[str, Any]] = []
    done = threading.Event()
    every_s = min(SAMPLE_S, 6.0 * minutes)

    def on_started(procs) -> None:
        def sample() -> None:
            t0 = time.monotonic()
            while True:
                memory.append({"t_s": round(time.monotonic() - t0),
                               **{r: _rss_mb(p.pid) for r, p in procs.items()}})
                if done.wait(every_s):
                    return

        threading.Thread(target=sample, daemon=True).start()

    result = run_realtime(SCENARIO, [f"scenario.duration_s={60 * minutes:g}"], out_dir,
                          on_started=on_started)
    done.set()
    report = _per_minute(result.recording) if result.recording.exists() else {}
    recorder = read_recorder_stats(result.recording)  # {} when there is none
    growth = _growth_mb_per_min([m for m in memory if m["t_s"] >= 30 * minutes])
    lag_p99 = max((x["p99_s"] for x in report.get("recorder_lag", [])), default=float("inf"))
    backlog_p99 = max((x["p99_s"] for x in recorder.get("backlog", [])), default=float("inf"))
    checks = {
        "no fault": result.exit_code in (ExitCode.OK, ExitCode.EXPECTATIONS),
        f"memory growth < {MAX_GROWTH_MB_PER_MIN:g} MB/min (second half)":
            bool(growth) and all(g < MAX_GROWTH_MB_PER_MIN for g in growth.values()),
        "every thumb sample recorded": report.get("thumb_samples_missing") == 0,
        f"recorder receipt lag p99 < {MAX_LAG_S:g} s": lag_p99 < MAX_LAG_S,
        f"recorder backlog p99 < {MAX_LAG_S:g} s": backlog_p99 < MAX_LAG_S,
        "the recorder refused nothing": recorder.get("refused") == {},
    }
    return {"minutes": minutes, "exit_code": int(result.exit_code), "message": result.message,
            "memory_mb": memory, "growth_mb_per_min": growth, **report,
            "recorder_backlog": recorder.get("backlog", []),
            "recorder_refused": recorder.get("refused"), "checks": checks,
            "passed": all(checks.values())}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--minutes", type=float, default=30.0,
                        help="how long the realtime hold runs (default 30)")
    parser.add_argument("--out", type=Path, default=Path("runs/soak"), help="output directory")


def main(args: argparse.Namespace) -> int:
    if not args.minutes > 0:
        raise InputError(f"--minutes {args.minutes:g}: must be > 0")
    from teleop_app.run import output_dir

    out = output_dir(args.out, "--out")
    verdict = soak(args.minutes, out)
    (out / "soak.json").write_text(json.dumps(verdict, indent=2) + "\n")
    lines = [f"soak: {args.minutes:g} min, run exit {verdict['exit_code']} ({verdict['message']})"]
    for row in verdict["memory_mb"]:
        lines.append(f"  {row['t_s']:5d} s  " + "  ".join(
            f"{r} {v:.0f} MB" for r, v in row.items() if r != "t_s" and v is not None))
    for role, rows in verdict.get("loops", {}).items():
        lines.append(f"  {role}: period error p99 {rows[-1]['period_err_p99_ms']:.2f} ms, late "
                     f"{100 * rows[-1]['late_share']:.2f} %, overruns per minute "
                     f"{[r['overruns'] for r in rows]}")
    for name, rows in (("receipt lag", verdict.get("recorder_lag", [])),
                       ("backlog", verdict["recorder_backlog"])):
        lines.append(f"  recorder {name} p99 per minute (ms): "
                     f"{[round(1e3 * r['p99_s'], 1) for r in rows]}")
    lines += [f"  {'PASS' if ok else 'FAIL'} {name}" for name, ok in verdict["checks"].items()]
    lines.append(f"  {out / 'soak.json'}")
    sys.stdout.write("\n".join(lines) + "\n")
    return ExitCode.OK if verdict["passed"] else ExitCode.EXPECTATIONS
