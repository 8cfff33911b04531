"""Where the dashboard's ``(key, msg, t)`` samples come from: live Zenoh or a recording.

Live: the run's Zenoh bus (``teleop_app.bus.zenoh_bus``) taps every stream of the session;
samples wait in Zenoh's own queues until the GUI thread polls the bus at screen rate, so the
dashboard never blocks the data path. A token bucket per stream keeps at most ``max_rate_hz``
samples per second; liveliness tokens mark a node gone the moment its process dies.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

from contract import messages
from gui.model import TokenBucket
from teleop_app.bus.credentials import Credentials
from teleop_app.bus.zenoh_bus import ZenohBus, ZenohConfig
from teleop_app.recording import read_recording

log = logging.getLogger(__name__)


class Sample(NamedTuple):
    key: str
    msg: messages.Message
    t: float


class Liveliness(NamedTuple):
    node: str
    alive: bool


class ZenohSource:
    """Every ``teleop/<session>/<node>/<stream>`` and liveliness token; ``drain()`` from the
    GUI thread."""

    def __init__(
        self,
        session: str,
        connect: Sequence[str] = (),
        listen: Sequence[str] = ZenohConfig.listen,
        max_rate_hz: float | None = 250.0,
        auth: Credentials | None = None,
    ) -> None:
        self._t0 = time.monotonic()
        self._bucket = TokenBucket(max_rate_hz)
        self._pending: list[Sample | Liveliness] = []
        self.bus = ZenohBus(session, ZenohConfig.of_run(session, auth, tuple(listen),
                                                        tuple(connect)))
        self.bus.subscribe_all(self._on_message)
        self.bus.watch_liveliness(lambda node, alive: self._pending.append(
            Liveliness(node, alive)))

    def now(self) -> float:
        """Receive-time clock of this source (s since it opened): the live time axis."""
        return time.monotonic() - self._t0

    def _on_message(self, key: str, msg: messages.Message, t: float) -> None:
        if self._bucket.keep(key, t):
            self._pending.append(Sample(key, msg, t))

    @property
    def dropped_decode(self) -> int:
        return self.bus.dropped_decode

    def drain(self) -> list[Sample | Liveliness]:
        """Everything received since the last call, decoded in this (the GUI) thread and
        stamped with this call's time (the bus's receipt time is when it is polled)."""
        self.bus.poll(self.now())
        out, self._pending = self._pending, []
        return out

    def close(self) -> None:
        self.bus.close()


def load_recording(path: str | Path) -> list[Sample]:
    """All messages of an MCAP recording in time order (for replay and reports), each at its
    sender's stamp on the run clock (see ``teleop_app.export.load_streams``)."""
    samples = [Sample(key, msg, msg.stamp) for key, msg, _log_time in read_recording(path)]
    samples.sort(key=lambda s: s.t)
    if not samples:
        log.warning("%s: the recording holds no messages", path)
    return samples
