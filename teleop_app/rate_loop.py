"""A realtime rate loop: sleep-then-spin to each cycle's start, with loop statistics.

Cycle ``k`` is scheduled at ``t0 + k / rate`` on ``time.perf_counter``'s clock (absolute
schedule, so errors never accumulate). The loop sleeps until ``spin_s`` before the start
and spins the rest (a sleep alone wakes 0.05–0.3 ms late; spinning longer would starve
Zenoh's threads on a 2-core machine). A late cycle runs at once; after ``MAX_BEHIND_S``
behind the schedule the loop skips the missed cycles (counted as overruns) instead of
bursting through them.

Statistics (``LoopStatsAccumulator``): period error ``|(s_k - s_{k-1}) - T|`` of the actual
cycle starts ``s_k``; lateness ``s_k - scheduled_k`` (``late_share`` = share later than
1 ms); overruns (a cycle ending after the next one's scheduled start); message latency
(receipt − sender stamp) and the traced end-to-end latency when the node is a device.
Percentiles come from 10 µs histograms, so reporting costs a few µs, never a sort.
"""

from __future__ import annotations

import ctypes
import logging
import os
import sys
import time
from collections.abc import Callable

import numpy as np

from contract.messages import LoopStats

log = logging.getLogger(__name__)

LATE_S = 1e-3
MAX_BEHIND_S = 0.05
WAIT_CHUNK_S = 0.1  # the longest sleep between two looks at stop() before a tick
_BIN_S = 1e-5
_N_BINS = 5000  # 50 ms; anything longer lands in the last bin (the max is kept exactly)


class Histogram:
    """Non-negative durations in 10 µs bins: count, percentiles (bin upper edge), exact max."""

    def __init__(self) -> None:
        self.counts = np.zeros(_N_BINS, dtype=np.int64)
        self.n = 0
        self.max_s = 0.0

    def add(self, value_s: float) -> None:
        value_s = max(0.0, value_s)
        self.counts[min(int(value_s / _BIN_S), _N_BINS - 1)] += 1
        self.n += 1
        if value_s > self.max_s:
            self.max_s = value_s

    def percentile_s(self, q: float) -> float:
        """Upper edge of the bin holding the ``q``-th percentile (0 when empty)."""
        if self.n == 0:
            return 0.0
        rank = int(np.searchsorted(np.cumsum(self.counts), q / 100.0 * self.n))
        return min((rank + 1) * _BIN_S, self.max_s)


class LoopStatsAccumulator:
    """Whole-run statistics of one rate loop, reported as a ``LoopStats`` message."""

    def __init__(self, node: str, rate_hz: float) -> None:
        self.node, self.rate_hz = node, rate_hz
        self.period_err = Histogram()
        self.latency = Histogram()
        self.e2e = Histogram()
        self.cycles = self.overruns = self.late = self.dropped_decode = self.stale_inputs = 0

    def cycle(self, period_err_s: float | None, lateness_s: float, overrun: bool) -> None:
        self.cycles += 1
        if period_err_s is not None:
            self.period_err.add(period_err_s)
        self.late += lateness_s > LATE_S
        self.overruns += overrun

    def report(self, faults: dict[str, str] | None = None) -> LoopStats:
        ms = 1e3
        pe, lat, e2e = self.period_err, self.latency, self.e2e
        return LoopStats(
            node=self.node,
            rate_hz=self.rate_hz,
            cycles=self.cycles,
            overruns=self.overruns,
            period_err_p50_ms=ms * pe.percentile_s(50),
            period_err_p99_ms=ms * pe.percentile_s(99),
            period_err_p999_ms=ms * pe.percentile_s(99.9),
            period_err_max_ms=ms * pe.max_s,
            late_share=self.late / self.cycles if self.cycles else 0.0,
            latency_p50_ms=ms * lat.percentile_s(50),
            latency_p99_ms=ms * lat.percentile_s(99),
            e2e_latency_p50_ms=ms * e2e.percentile_s(50),
            e2e_latency_p99_ms=ms * e2e.percentile_s(99),
            dropped_decode=self.dropped_decode,
            faults=dict(faults or {}),
            stale_inputs=self.stale_inputs,
        )


def realtime_priority(priority: int) -> bool:
    """Run the calling thread (and the threads it starts from now on) under SCHED_FIFO.

    A 1 kHz loop on a busy 2-core machine keeps its period only if the kernel runs it
    before ordinary processes; the loops sleep most of each period and the kernel's RT
    throttling (95 % per second) bounds the rest. A node process calls it before opening
    its Zenoh session (Zenoh's threads inherit ``priority``) and again with ``priority + 1``
    for its rate loop, which so also preempts its own Zenoh threads. ``priority <= 0`` or
    no permission: unchanged, False.
    """
    if priority <= 0 or not hasattr(os, "sched_setscheduler"):
        return False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError) as exc:
        log.info("no realtime priority (%s): running as an ordinary process", exc)
        return False
    return True


def ordinary_priority() -> None:
    """Put the calling thread back under the ordinary scheduler (threads it started keep theirs)."""
    if hasattr(os, "sched_setscheduler"):
        try:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            log.debug("scheduler unchanged")


def lower_timer_slack() -> None:
    """Ask Linux for 1 ns timer slack (default 50 µs) so sleeps wake closer to their target."""
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None).prctl(29, 1, 0, 0, 0)  # PR_SET_TIMERSLACK
        except (OSError, AttributeError):
            log.debug("timer slack unchanged")


class RateLoop:
    """Calls ``cycle(k, t_k)`` at ``rate_hz`` from ``t0`` (perf_counter) for ``duration_s``."""

    def __init__(
        self,
        rate_hz: float,
        t0: float,
        duration_s: float,
        stats: LoopStatsAccumulator,
        spin_s: float = 5e-5,
    ) -> None:
        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be > 0, got {rate_hz!r}")
        self.period = 1.0 / rate_hz
        self.t0, self.stats, self.spin_s = t0, stats, spin_s
        self.n_cycles = round(duration_s * rate_hz)
        self.lateness_s = 0.0  # how late the running cycle started

    def run(self, cycle: Callable[[int, float], None], stop: Callable[[], bool]) -> int:
        """Run until the end or ``stop()``; returns the number of cycles run."""
        clock, sleep, period, t0 = time.perf_counter, time.sleep, self.period, self.t0
        k, prev_start, ran = 0, None, 0
        while k < self.n_cycles and not stop():
            target = t0 + k * period
            remaining = target - clock()
            while remaining > WAIT_CHUNK_S:  # a long wait (the start) still hears stop()
                sleep(WAIT_CHUNK_S)
                if stop():
                    return ran
                remaining = target - clock()
            if remaining > self.spin_s:
                sleep(remaining - self.spin_s)
            while clock() < target:
                pass
            start = clock()
            self.lateness_s = start - target
            cycle(k, k * period)
            ran += 1
            end = clock()
            err = None if prev_start is None else abs(start - prev_start - period)
            self.stats.cycle(err, start - target, end > target + period)
            prev_start = start
            k += 1
            behind = end - (t0 + k * period)
            if behind > MAX_BEHIND_S:
                skipped = int(behind / period)
                self.stats.overruns += skipped
                k += skipped
                prev_start = None
        return ran
