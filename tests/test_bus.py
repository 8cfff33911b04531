"""The two buses behind one interface: in-memory (lockstep) and Zenoh (realtime)."""

import time

import pytest

from contract.messages import DeviceState, ObjectCommand
from contract.streams import NOT_A_STREAM, WRONG_TYPE
from teleop_app.bus.inbox import Inbox
from teleop_app.bus.memory import MemoryBus
from teleop_app.bus.zenoh_bus import ZenohBus, ZenohConfig
from teleop_app.impairment import NetworkConfig
from teleop_app.launcher import free_loopback_port


def _wait_for(predicate, bus, timeout=5.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        bus.poll(time.perf_counter())
        if predicate():
            return True
        time.sleep(0.005)
    return False


@pytest.fixture
def zenoh_pair():
    hub = f"tcp/127.0.0.1:{free_loopback_port()}"
    a = ZenohBus("bustest", ZenohConfig(listen=(hub,)))
    b = ZenohBus("bustest", ZenohConfig(connect=(hub,)),
                 network=NetworkConfig(delay_ms=200.0), seed=1)
    a.hub = hub
    yield a, b
    b.close()
    a.close()


def test_memory_bus_delivers_after_the_impairment_delay_only_on_impaired_streams():
    bus = MemoryBus(NetworkConfig(delay_ms=10.0))
    got = []
    bus.subscribe("thumb/state", lambda k, m, t: got.append((k, t)))
    bus.subscribe("master/object_cmd", lambda k, m, t: got.append((k, t)))
    bus.publish("thumb/state", DeviceState(seq=1, stamp=0.0))
    bus.publish("master/object_cmd", ObjectCommand(seq=1, stamp=0.0))
    for t in (0.0, 0.005, 0.0099, 0.0101):
        bus.poll(t)
    assert got == [("thumb/state", 0.0), ("master/object_cmd", 0.0101)]


def test_zenoh_messages_cross_and_the_impaired_stream_is_delayed(zenoh_pair):
    a, b = zenoh_pair
    got = []
    b.subscribe("thumb/state", lambda k, m, t: got.append((k, m.seq, time.perf_counter())))
    b.subscribe("master/object_cmd", lambda k, m, t: got.append((k, m.seq, time.perf_counter())))
    time.sleep(0.3)  # let the subscriptions propagate
    t_sent = time.perf_counter()
    a.publish("thumb/state", DeviceState(seq=7, stamp=0.0, p_Nm=[0.01, 0.0, 0.0]), origin=0.5)
    a.publish("master/object_cmd", ObjectCommand(seq=3, stamp=0.0))
    assert _wait_for(lambda: len(got) == 2, b)
    (k1, s1, t1), (k2, s2, t2) = got
    assert (k1, s1) == ("thumb/state", 7) and (k2, s2) == ("master/object_cmd", 3)
    # 200 ms one-way delay on the impaired stream only (wide: a shared host may stall tens of ms)
    assert t1 - t_sent < 0.2 <= t2 - t_sent
    assert b.origin_of("thumb/state", 7) == 0.5


def test_undecodable_payloads_are_dropped_and_counted(zenoh_pair):
    a, b = zenoh_pair
    inbox = Inbox(["thumb/state"])
    b.subscribe("thumb/state", inbox.offer)
    time.sleep(0.3)
    for payload in (b"not json", b'{"type":"device_state","v":99}', b'{"type":"nope","v":1}'):
        a._zs.put("teleop/bustest/thumb/state", payload)
    a.publish("thumb/state", DeviceState(seq=1, stamp=0.0))
    assert _wait_for(lambda: inbox.read(time.perf_counter())["thumb/state"] is not None, b)
    assert b.dropped_decode == 3
    assert b.rejected == {("thumb/state", "not JSON"): 1,
                          ("thumb/state", "schema version is not 1"): 1,
                          ("thumb/state", "unknown message type"): 1}


def test_a_message_on_the_wrong_stream_or_an_unknown_key_is_dropped_and_counted(zenoh_pair):
    """The recorder's tap sees every key: a DeviceState on the object-command stream and a
    made-up key are dropped and counted; the real command gets through."""
    a, b = zenoh_pair
    tap = ZenohBus("bustest", ZenohConfig(connect=(a.hub,)))
    try:
        seen = []
        tap.subscribe_all(lambda k, m, t: seen.append((k, type(m).__name__)))
        time.sleep(0.3)
        a._zs.put("teleop/bustest/master/object_cmd", DeviceState(seq=9, stamp=0.0).encode())
        a._zs.put("teleop/bustest/made/up", ObjectCommand(seq=9, stamp=0.0).encode())
        a.publish("master/object_cmd", ObjectCommand(seq=1, stamp=0.0))
        assert _wait_for(lambda: seen, tap)
        assert seen == [("master/object_cmd", "ObjectCommand")]
        assert tap.rejected == {("master/object_cmd", WRONG_TYPE): 1, ("made/up", NOT_A_STREAM): 1}
    finally:
        tap.close()


def test_the_payload_tap_hands_over_every_key_s_bytes_as_they_came_and_nothing_else(zenoh_pair):
    """The recorder's tap: no decoding (the recorder checks the envelope), so a made-up key and
    a payload of the wrong type come through too; a tap is its bus's only subscription."""
    a, _ = zenoh_pair
    tap = ZenohBus("bustest", ZenohConfig(connect=(a.hub,)))
    try:
        seen = []
        tap.subscribe_payloads(lambda k, p, t: seen.append((k, p)))
        with pytest.raises(RuntimeError, match="only subscription"):
            tap.subscribe("thumb/state", lambda k, m, t: None)
        with pytest.raises(RuntimeError, match="only subscription"):
            tap.subscribe_all(lambda k, m, t: None)
        time.sleep(0.3)
        wrong = DeviceState(seq=9, stamp=0.0).encode()
        a._zs.put("teleop/bustest/master/object_cmd", wrong)
        a._zs.put("teleop/bustest/made/up", b"not json")
        assert _wait_for(lambda: len(seen) == 2, tap)
        assert seen == [("master/object_cmd", wrong), ("made/up", b"not json")]
    finally:
        tap.close()


def test_liveliness_tokens_appear_and_disappear(zenoh_pair):
    a, b = zenoh_pair
    events = []
    b.watch_liveliness(lambda node, alive: events.append((node, alive)))
    a.declare_alive("launcher")
    assert _wait_for(lambda: ("launcher", True) in events, b)
    a.close()
    assert _wait_for(lambda: ("launcher", False) in events, b)


def test_session_names_must_be_one_key_chunk():
    with pytest.raises(ValueError, match="session name"):
        ZenohBus("a/b")
