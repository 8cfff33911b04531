"""Fault rules: when an input counts as stale, and what a fault names.

Staleness is judged on *receipt age* (receiver clock now − when the newest message of the
stream arrived) against the stream's own period, measured from the messages themselves as
``(stamp_last − stamp_first) / (seq_last − seq_first)`` (exact under loss, needs no
configuration, works across machines).

- An unimpaired stream is stale when its receipt age exceeds 3 periods (docs/runtime.md).
- On the impaired master <-> slave channel silence is *expected*: a 50 % loss or a 300 ms
  outage is the scenario, not a fault. There the newest message is held (nodes dedupe by
  ``seq`` and judge freshness by ``stamp``) and the stream counts as stale only when its
  silence exceeds what the configured impairment explains: 3 periods + 2 jitter + the
  reorder hold + the longest outage + the run of consecutive losses whose probability is
  below ``LOSS_RUN_PROBABILITY`` (``ceil(ln p / ln loss)`` periods; 30 at 50 % loss).
- A stream not received yet is ``None`` without a fault (a dead publisher is seen by its
  liveliness); its limit is known from its second message on.
- A publisher whose liveliness token is gone makes all its streams stale at once.
- A message stamped more than ``CLOCK_SKEW_S`` after its receipt is refused ("stamp from
  the future"): two hosts' clocks must agree to within it (the start announcement has the
  same window). An older ``seq`` with a newer ``stamp`` than the held message means the
  publisher's numbering restarted (or the held message had jumped ahead): the stream follows
  it (counted as a resync) instead of refusing every message after a jump.

A stale input is passed to the node as ``None`` at once (the master station fades its
forces within 20 ms, the slave holds its last target). It becomes a *fault of the run*
(exit 3, naming the publishing node) when it stays stale beyond
``max(limit, FAULT_STALE_MIN_S)``: on a 2-core machine a 1 kHz stream shows receipt
gaps of 3–8 ms under load (scheduling and Zenoh delivery jitter), and on a fresh CI host
a stream of a healthy run once went silent for 100 ms; the nodes ride through such gaps
safely (fade and hold at 3 periods) and the run goes on, while a node that hangs or
freezes is stopped 250 ms later. A lost liveliness token is a fault at once.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from teleop_app.impairment import REORDER_HOLD_S, NetworkConfig

STALE_PERIODS = 3.0
#: how far two hosts' clocks may disagree: a start time or a stamp further ahead is refused
CLOCK_SKEW_S = 5.0
FAULT_STALE_MIN_S = 0.25
LOSS_RUN_PROBABILITY = 1e-9


class Fault(NamedTuple):
    """A runtime fault: the node at fault, the stream (if any) and why."""

    node: str
    key: str
    reason: str

    def __str__(self) -> str:
        where = f" ({self.key})" if self.key else ""
        return f"node '{self.node}'{where}: {self.reason}"


class StaleLimit(NamedTuple):
    """The stale limit of one stream as ``periods * period_s + extra_s`` (module docstring)."""

    periods: float
    extra_s: float

    def of(self, period_s: float) -> float:
        return self.periods * period_s + self.extra_s


def stale_limit(network: NetworkConfig | None = None) -> StaleLimit:
    """The limit's terms; ``network`` given for an impaired stream."""
    if network is None:
        return StaleLimit(STALE_PERIODS, 0.0)
    if network.loss >= 1.0:
        return StaleLimit(STALE_PERIODS, math.inf)
    loss_run = 0 if network.loss <= 0.0 else math.ceil(
        math.log(LOSS_RUN_PROBABILITY) / math.log(network.loss)
    )
    reorder = REORDER_HOLD_S if network.reorder > 0.0 else 0.0
    return StaleLimit(STALE_PERIODS + loss_run,
                      2e-3 * network.jitter_ms + reorder + network.longest_outage_s)


def stale_limit_s(period_s: float, network: NetworkConfig | None = None) -> float:
    """Largest receipt age of a fresh input; ``network`` given for an impaired stream."""
    return stale_limit(network).of(period_s)

FAULT_TAIL_S = 0.2
"""How long a run goes on after a fault before it stops: the force fade (<= 20 ms) and the
slave's hold are then in the recording."""
