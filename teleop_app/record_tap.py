"""The realtime recorder's tap: every payload of the run stored as it came, or refused.

A payload on a stream key of the run whose envelope reads as the stream's type
(contract.envelope) goes to the recording under that key, with its receipt time as log time;
anything else is refused and counted by stream and reason (:attr:`RecordTap.refused`).
How far behind its receipt each message was stored is kept per minute of run time
(:class:`Backlog`); both go into the recording's ``recorder`` metadata at its end
(:meth:`RecordTap.metadata`, read back by :func:`teleop_app.recording.read_recorder_stats`).
"""

from __future__ import annotations

import collections
import json
import math
import time
from collections.abc import Callable

import numpy as np

from contract.envelope import envelope_of
from contract.errors import DecodeError
from contract.streams import BY_KEY, NOT_A_STREAM
from teleop_app.recording import McapRecorder

MINUTE_S = 60.0


class Backlog:
    """Per minute of run time (by receipt): the median, p99 and max of how long a message
    waited between its receipt and its writing (s). Constant memory: log-spaced bins of
    ``1 / BINS_PER_DECADE`` decade from 1 µs (a percentile is its bin's upper edge, at most
    5 % above the value; the max is exact)."""

    BINS_PER_DECADE = 50
    _FLOOR_S, _DECADES = 1e-6, 9

    def __init__(self) -> None:
        self.minutes: list[dict[str, float]] = []
        self._minute: int | None = None
        self._counts = [0] * (self.BINS_PER_DECADE * self._DECADES)
        self._max = 0.0

    def add(self, t_receipt: float, wait_s: float) -> None:
        minute = int(t_receipt // MINUTE_S)
        if minute != self._minute:
            self._close()
            self._minute = minute
        decades = math.log10(max(wait_s, self._FLOOR_S) / self._FLOOR_S)
        self._counts[min(int(decades * self.BINS_PER_DECADE), len(self._counts) - 1)] += 1
        self._max = max(self._max, wait_s)

    def summary(self) -> list[dict[str, float]]:
        """Every minute, the running one closed (call it at the end)."""
        self._close()
        self._minute = None
        return list(self.minutes)

    def _close(self) -> None:
        n = sum(self._counts)
        if self._minute is not None and n:
            rank = np.cumsum(self._counts)

            def edge(q: float) -> float:
                i = int(np.searchsorted(rank, q * n))
                return min(self._FLOOR_S * 10 ** ((i + 1) / self.BINS_PER_DECADE), self._max)

            self.minutes.append({"minute": self._minute, "median_s": edge(0.5),
                                 "p99_s": edge(0.99), "max_s": self._max})
        self._counts = [0] * len(self._counts)
        self._max = 0.0


class RecordTap:
    """``tap(key, payload, t_receipt)`` for
    :meth:`~teleop_app.bus.zenoh_bus.ZenohBus.subscribe_payloads`; ``run_time(t)`` is the run
    time of a ``perf_counter`` time ``t`` (a receipt's is its log time)."""

    def __init__(self, recorder: McapRecorder, run_time: Callable[[float], float]) -> None:
        self.recorder = recorder
        self.run_time = run_time
        self.refused: collections.Counter[tuple[str, str]] = collections.Counter()
        self.backlog = Backlog()

    def __call__(self, key: str, payload: bytes, t_receipt: float) -> None:
        stream = BY_KEY.get(key)
        try:
            if stream is None:
                raise DecodeError(NOT_A_STREAM)
            envelope = envelope_of(payload, stream.type)
        except DecodeError as exc:
            self.refused[key, exc.reason] += 1
            return
        t = self.run_time(t_receipt)
        self.recorder.add(key, stream.type, envelope, payload, t, flush=False)
        self.backlog.add(t, time.perf_counter() - t_receipt)

    def metadata(self, more_refused: collections.Counter[tuple[str, str]] | None = None
                 ) -> dict[str, str]:
        """The recording's ``recorder`` metadata: messages stored, refused ones by
        ``"<stream>: <reason>"``, and the per-minute backlog (JSON values)."""
        refused = self.refused + (more_refused or collections.Counter())
        return {"messages": str(self.recorder.count),
                "refused": json.dumps({f"{k}: {r}": n for (k, r), n in sorted(refused.items())}),
                "backlog": json.dumps(self.backlog.summary())}
