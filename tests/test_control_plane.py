"""The control plane has limits: a start announcement far from now is refused, and a node
waiting for its first tick still stops when asked."""

from __future__ import annotations

import logging
import threading
import time

from teleop_app.bus.zenoh_bus import START_WINDOW_S, ZenohBus, ZenohConfig
from teleop_app.launcher import free_loopback_port
from teleop_app.rate_loop import LoopStatsAccumulator, RateLoop


def _pair():
    hub = f"tcp/127.0.0.1:{free_loopback_port()}"
    launcher = ZenohBus("ctl", ZenohConfig(listen=(hub,)))
    node = ZenohBus("ctl", ZenohConfig(connect=(hub,)))
    node.declare_alive("master")  # listens for the start, then shows itself
    time.sleep(0.5)
    return launcher, node


def test_a_start_far_from_now_is_refused_and_one_near_now_accepted(caplog):
    launcher, node = _pair()
    try:
        with caplog.at_level(logging.WARNING, logger="teleop_app.bus.zenoh_bus"):
            for offset in (20.0, -20.0, float("nan"), 4 * START_WINDOW_S):
                launcher.announce_start(time.time() + offset)
            assert node.wait_start(0.5, lambda: False) is None
        assert caplog.text.count("refused a start announcement") == 4
        t0 = time.time() + 0.3
        launcher.announce_start(t0)
        assert node.wait_start(2.0, lambda: False) == t0
    finally:
        node.close()
        launcher.close()


def test_a_loop_waiting_for_a_far_start_stops_when_asked():
    stats = LoopStatsAccumulator("master", 1000.0)
    loop = RateLoop(1000.0, time.perf_counter() + 20.0, 1.0, stats)
    stop = threading.Event()
    threading.Timer(0.2, stop.set).start()
    t = time.perf_counter()
    assert loop.run(lambda k, t: None, stop.is_set) == 0
    assert time.perf_counter() - t < 0.2 + 0.15  # one wait chunk at most after the stop
