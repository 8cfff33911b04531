"""The realtime recorder's tap: every payload of the run stored as it came, or refused.

A payload on a stream key of the run whose envelope reads as the stream's type
(contract.envelope) goes to the recording under that key, with the receipt time as log time;
anything else is refused and counted by stream and reason (:attr:`RecordTap.refused`).
"""

from __future__ import annotations

import collections
from collections.abc import Callable

from contract.envelope import envelope_of
from contract.errors import DecodeError
from contract.streams import BY_KEY, NOT_A_STREAM
from teleop_app.recording import McapRecorder


class RecordTap:
    """``tap(key, payload, t)`` for :meth:`~teleop_app.bus.zenoh_bus.ZenohBus.subscribe_payloads`;
    ``clock()`` gives each message its own receipt time (one poll may drain a long batch)."""

    def __init__(self, recorder: McapRecorder, clock: Callable[[], float]) -> None:
        self.recorder = recorder
        self.clock = clock
        self.refused: collections.Counter[tuple[str, str]] = collections.Counter()

    def __call__(self, key: str, payload: bytes, _t: float) -> None:
        stream = BY_KEY.get(key)
        try:
            if stream is None:
                raise DecodeError(NOT_A_STREAM)
            envelope = envelope_of(payload, stream.type)
        except DecodeError as exc:
            self.refused[key, exc.reason] += 1
            return
        self.recorder.add(key, stream.type, envelope, payload, self.clock(), flush=False)
