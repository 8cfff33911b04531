"""The newest message per subscribed stream, with the staleness rule of ``faults``.

One inbox per node. ``offer`` is the bus handler: it keeps a message only when its ``seq``
is newer than the one held (a repeated ``seq`` is a duplicate, an older one arrived out of
order; both are counted and ignored), except that an older ``seq`` with a newer ``stamp``
is a publisher whose numbering restarted or had jumped ahead (followed, counted as a
resync), and a stamp more than ``CLOCK_SKEW_S`` after its receipt is refused
(``rejected``). ``read(t)`` gives the node its inputs: the newest
message, or ``None`` when never received, stale or its publisher is gone (see
``teleop_app.faults``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable

from contract.messages import Message
from contract.streams import IMPAIRED
from teleop_app.faults import CLOCK_SKEW_S, FAULT_STALE_MIN_S, Fault, stale_limit
from teleop_app.impairment import NetworkConfig

#: the reason a message stamped after its receipt by more than CLOCK_SKEW_S is refused
FUTURE_STAMP = "stamp from the future"
_EPS_S = 1e-6  # exactly 3 periods old is still fresh, whatever the float rounding
_FAULT_MIN_S = FAULT_STALE_MIN_S + _EPS_S


class _Stream:
    __slots__ = (
        "key", "node", "terms", "msg", "t_receipt", "first", "limit_s", "fault_s",
        "duplicates", "reordered", "gaps", "stale_cycles", "resyncs", "future",
    )

    def __init__(self, key: str, network: NetworkConfig | None) -> None:
        self.key = key
        self.node = key.split("/", 1)[0]
        self.terms = stale_limit(network)
        self.msg: Message | None = None
        self.t_receipt = -math.inf
        self.first: tuple[int, float] | None = None  # (seq, stamp) of the first message
        self.limit_s = math.inf  # until the period is known
        self.fault_s = math.inf
        self.duplicates = self.reordered = self.gaps = self.stale_cycles = 0
        self.resyncs = self.future = 0


class Inbox:
    """Inputs of one node keyed ``"<node>/<stream>"``; staleness judged at ``read``."""

    def __init__(
        self,
        keys: Iterable[str],
        network: NetworkConfig | None = None,
        track_latency: bool = False,
    ) -> None:
        network = network or NetworkConfig()
        self._streams = {
            k: _Stream(k, network if k in IMPAIRED else None) for k in keys
        }
        self._lost: set[str] = set()
        self.faults: dict[str, Fault] = {}
        self.latency_s: list[float] | None = [] if track_latency else None

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(self._streams)

    def offer(self, key: str, msg: Message, t: float) -> None:
        """Bus handler: keep ``msg`` if its ``seq`` is newer than the held one."""
        s = self._streams.get(key)
        if s is None:
            return
        seq, held = msg.seq, s.msg
        if msg.stamp > t + CLOCK_SKEW_S:
            s.future += 1
            return
        resync = False
        if held is not None:
            last = held.seq
            if seq <= last:
                if seq == last or msg.stamp <= held.stamp:
                    if seq == last:
                        s.duplicates += 1
                    else:
                        s.reordered += 1
                    return
                s.resyncs += 1
                resync = True
            elif seq > last + 1:
                s.gaps += seq - last - 1
        s.msg, s.t_receipt = msg, t
        first = s.first
        if first is None or resync:
            s.first = (seq, msg.stamp)
        elif seq > first[0] and msg.stamp > first[1]:
            limit = s.terms.of((msg.stamp - first[1]) / (seq - first[0])) + _EPS_S
            s.limit_s = limit
            s.fault_s = limit if limit > _FAULT_MIN_S else _FAULT_MIN_S
        if self.latency_s is not None:
            self.latency_s.append(t - msg.stamp)

    def set_lost(self, node: str, lost: bool = True) -> None:
        """Liveliness of a publisher: a lost node's streams read as ``None`` and fault."""
        if lost:
            self._lost.add(node)
        else:
            self._lost.discard(node)

    def read(self, t: float, own_stall_s: float = 0.0) -> dict[str, Message | None]:
        """The node's inputs at ``t``; records a ``Fault`` per stream that went stale.

        ``own_stall_s`` (realtime: how late this cycle started) is not counted in the receipt
        age: while the receiver itself was not running, what was sent to it could not be
        received, and that is not the publisher's fault.
        """
        inputs: dict[str, Message | None] = {}
        if own_stall_s > 0.0:
            t -= own_stall_s
        lost = self._lost
        for key, s in self._streams.items():
            if lost and s.node in lost:
                inputs[key] = None
                self._fault(s, "liveliness lost")
            elif s.msg is None:
                inputs[key] = None
            elif t - s.t_receipt > s.limit_s:
                inputs[key] = None
                s.stale_cycles += 1
                if t - s.t_receipt > s.fault_s:
                    self._fault(s, f"stale: no data for {1e3 * (t - s.t_receipt):.1f} ms "
                                   f"(inputs older than {1e3 * s.limit_s:.1f} ms are None)")
            else:
                inputs[key] = s.msg
        return inputs

    def _fault(self, s: _Stream, reason: str) -> None:
        if s.key not in self.faults:
            self.faults[s.key] = Fault(s.node, s.key, reason)

    def counters(self) -> dict[str, dict[str, int]]:
        """Duplicates, out-of-order, missing (seq gaps) messages, stale cycles, resyncs and
        refused future stamps per stream."""
        return {
            k: {"duplicates": s.duplicates, "reordered": s.reordered, "gaps": s.gaps,
                "stale_cycles": s.stale_cycles, "resyncs": s.resyncs, "future": s.future}
            for k, s in self._streams.items()
        }

    def stale_cycles(self) -> int:
        """Cycles in which some input was passed as ``None`` for staleness."""
        return sum(s.stale_cycles for s in self._streams.values())
