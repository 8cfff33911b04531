"""The seeded impairment model: rates, delay bounds, outages, reproducibility."""

import numpy as np
import pytest

from contract.messages import ObjectCommand
from teleop_app.bus.base import DelayLine
from teleop_app.bus.inbox import Inbox
from teleop_app.faults import CLOCK_SKEW_S, stale_limit_s
from teleop_app.impairment import REORDER_HOLD_S, Impairment, NetworkConfig


def _decisions(net, seed=1, stream="master/object_cmd", n=20000, period=0.005):
    imp = Impairment(net, seed, stream)
    return [imp.decide(i * period) for i in range(n)]


def test_loss_rate_matches_probability_within_binomial_bounds():
    n, p = 20000, 0.3
    lost = sum(not d.delays_s for d in _decisions(NetworkConfig(loss=p), n=n))
    sigma = np.sqrt(n * p * (1 - p))
    assert abs(lost - n * p) < 5 * sigma


def test_delay_is_uniform_within_delay_plus_minus_jitter():
    delays = np.array([d.delays_s[0] for d in _decisions(NetworkConfig(delay_ms=20, jitter_ms=5))])
    assert delays.min() >= 0.015 and delays.max() <= 0.025
    assert abs(delays.mean() - 0.020) < 1e-4  # uniform: mean 20 ms, sd 5/sqrt(3) ms
    assert abs(delays.std() - 0.005 / np.sqrt(3)) < 1e-4


def test_jitter_larger_than_delay_is_clipped_at_zero():
    delays = [d.delays_s[0] for d in _decisions(NetworkConfig(delay_ms=1, jitter_ms=4), n=2000)]
    assert min(delays) == 0.0 and max(delays) <= 0.005


def test_outage_drops_exactly_the_messages_sent_inside_it():
    net = NetworkConfig(outages=((1.0, 1.3),))
    ds = _decisions(net, n=400)
    dropped = [i * 0.005 for i, d in enumerate(ds) if not d.delays_s]
    assert all(d.dropped_by == "outage" for d in ds if not d.delays_s)
    assert len(dropped) == 60 and dropped[0] == pytest.approx(1.0) and dropped[-1] < 1.3


def test_duplicate_and_reorder_rates():
    ds = _decisions(NetworkConfig(duplicate=0.1, reorder=0.2, delay_ms=5), n=20000)
    dup = sum(len(d.delays_s) == 2 for d in ds) / len(ds)
    held = sum(d.delays_s[0] == pytest.approx(0.005 + REORDER_HOLD_S) for d in ds) / len(ds)
    assert abs(dup - 0.1) < 0.01 and abs(held - 0.2) < 0.015


def test_same_seed_same_draws_other_seed_or_stream_other_draws():
    net = NetworkConfig(delay_ms=10, jitter_ms=3, loss=0.2)
    assert _decisions(net, seed=7) == _decisions(net, seed=7)
    assert _decisions(net, seed=7) != _decisions(net, seed=8)
    assert _decisions(net, stream="slave/object_feedback") != _decisions(net)


def test_draws_do_not_depend_on_the_configuration():
    """Five draws per message whatever happens: the loss pattern is unchanged by jitter."""
    a = [not d.delays_s for d in _decisions(NetworkConfig(loss=0.4))]
    b = [not d.delays_s for d in _decisions(NetworkConfig(loss=0.4, jitter_ms=3, duplicate=0.5))]
    assert a == b


@pytest.mark.parametrize(
    "kwargs",
    [{"loss": 1.5}, {"loss": float("nan")}, {"delay_ms": -1}, {"jitter_ms": float("inf")},
     {"outages": ((2.0, 1.0),)}, {"outages": ((1.0,),)}],
)
def test_invalid_network_config_is_rejected_with_the_key(kwargs):
    with pytest.raises(ValueError, match="network"):
        NetworkConfig(**kwargs)


def test_reordered_and_duplicated_messages_are_detected_by_seq():
    """A delay line with reordering and duplication feeds an inbox: the inbox keeps the newest."""
    net = NetworkConfig(delay_ms=2, duplicate=0.3, reorder=0.3)
    line, inbox = DelayLine(), Inbox(["master/object_cmd"], net)
    imp = Impairment(net, 3, "master/object_cmd")
    newest = []
    for i in range(1, 2001):
        t = i * 0.005
        line.offer("master/object_cmd", ObjectCommand(seq=i, stamp=t), t, imp, inbox.offer)
        line.deliver_due(t)
        held = inbox.read(t)["master/object_cmd"]
        newest.append(held.seq if held else 0)
    c = inbox.counters()["master/object_cmd"]
    assert c["duplicates"] > 100 and c["reordered"] > 100
    assert c["resyncs"] == c["future"] == 0  # reordering never looks like a restart
    assert all(b >= a for a, b in zip(newest, newest[1:], strict=False))  # never goes back


def test_a_seq_jump_or_a_restarted_publisher_does_not_lock_the_stream_out():
    """One message with seq + 10**6 (a publisher's bug) is taken, and the next real message
    (older seq, newer stamp) resynchronises the stream instead of being refused as
    reordered for ever; a restarted publisher (seq from 1 again) likewise; a stamp more than
    CLOCK_SKEW_S after its receipt is refused, so no message can hold the stream that long."""
    key = "master/object_cmd"
    inbox = Inbox([key])
    for i in range(1, 11):
        inbox.offer(key, ObjectCommand(seq=i, stamp=i * 0.005), i * 0.005)
    inbox.offer(key, ObjectCommand(seq=10**6, stamp=0.052), 0.052)
    inbox.offer(key, ObjectCommand(seq=11, stamp=0.055), 0.055)
    assert inbox.read(0.055)[key].seq == 11
    inbox.offer(key, ObjectCommand(seq=10, stamp=0.050), 0.056)  # a late one: still reordered
    inbox.offer(key, ObjectCommand(seq=1, stamp=0.060), 0.060)  # the publisher restarted
    inbox.offer(key, ObjectCommand(seq=2, stamp=0.065), 0.065)
    inbox.offer(key, ObjectCommand(seq=3, stamp=0.070 + CLOCK_SKEW_S + 0.1), 0.070)
    inbox.offer(key, ObjectCommand(seq=4, stamp=0.075), 0.075)
    assert inbox.read(0.075)[key].seq == 4
    c = inbox.counters()[key]
    assert (c["resyncs"], c["reordered"], c["future"]) == (2, 1, 1)
    assert c["gaps"] == 10**6 - 11 + 1  # the jump's gap is counted, once


def test_stale_limit_under_loss_and_outage():
    period = 0.005
    assert stale_limit_s(period) == pytest.approx(0.015)
    net = NetworkConfig(loss=0.5, outages=((1.0, 1.3),))
    # 3 periods + 300 ms outage + 30 lost in a row (0.5**30 < 1e-9 <= 0.5**29)
    assert stale_limit_s(period, net) == pytest.approx(0.015 + 0.3 + 30 * period)
