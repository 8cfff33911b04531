"""``teleop node ROLE``: one realtime process of a run (what the launcher starts per node).

    teleop node slave --scenario S.toml --session NAME [--set k=v ...] [--out DIR]
                      [--connect EP ...] [--credentials FILE] [--listen EP ...]
                      [--rt-priority N]

ROLE is a stepping node (``thumb``, ``index``, ``master``, ``slave``: built by
``teleop_app.system.build_node``) or ``recorder`` (writes ``DIR/recording.mcap``). A process:
opens its Zenoh session, subscribes, listens for the start, declares its liveliness token,
waits for the launcher's shared start time, then steps its node in a ``RateLoop`` until the
scenario's end, Ctrl-C/SIGTERM, or the launcher's token disappearing. Its session is closed
on every exit path. With ``--credentials`` (what the launcher passes) it joins the run
authenticated as its role (teleop_app.bus.credentials); without, as an open peer.

Each cycle ``k`` (at ``t_k = phase + k / rate`` on the run clock, see ``loop_phase_s``): poll
the bus (decode, impairment of the master <-> slave streams), read the inbox (staleness ->
``None``), step, stamp (``seq``, ``stamp = t_k``) and publish. The process runs under
SCHED_FIFO when allowed (``--rt-priority``; see ``rate_loop.realtime_priority``), after a
``gc.freeze()`` of everything the node built.
Every second, at a new fault and at the end the process publishes its cumulative
``LoopStats`` on ``<node>/loop_stats`` (``faults`` names stale inputs; the launcher turns
them into the run's fault).

Trace (for the end-to-end latency): each message on a stream of ``TRACE`` carries as its
attachment the origin time of the input it was made from, so the thumb device can measure
"its sample -> the force it causes at it" (``LoopStats.e2e_latency_*``).
"""

from __future__ import annotations

import argparse
import gc
import logging
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from contract.errors import ExitCode
from contract.messages import Message
from contract.node import Node
from contract.streams import RECORDER, ROLES, TRACE, TRACE_END, stats_key
from contract.streams import key as stream_key
from teleop_app.bus.credentials import load as load_credentials
from teleop_app.bus.inbox import FUTURE_STAMP, Inbox
from teleop_app.bus.mesh import LAUNCHER, peers_of
from teleop_app.bus.zenoh_bus import ZenohBus, ZenohConfig
from teleop_app.rate_loop import (
    LoopStatsAccumulator,
    RateLoop,
    lower_timer_slack,
    ordinary_priority,
    realtime_priority,
)

if TYPE_CHECKING:
    from teleop_app.scenario import Scenario

log = logging.getLogger(__name__)

START_TIMEOUT_S = 120.0
STATS_EVERY_S = 1.0
RT_PRIORITY = {"recorder": 5}  # SCHED_FIFO priority of the Zenoh threads by role
WRITER_RT_PRIORITY = 1  # the recorder's decoding and writing thread
DEFAULT_RT_PRIORITY = 10
#: the rate loop's priority above its Zenoh threads: the master station's loop (the paper's
#: f_m, timing targets in docs/runtime.md) wins the CPU over the other loops when they collide
LOOP_BOOST = {"master": 2}
_TRACE_SOURCES = frozenset(TRACE.values()) - frozenset(TRACE)  # streams that start a trace


class RunClock:
    """Run time in seconds: ``perf_counter`` minus the shared start (set at the start)."""

    def __init__(self) -> None:
        self.t0 = time.perf_counter()

    def start_at_epoch(self, t0_epoch: float) -> None:
        self.t0 = time.perf_counter() + (t0_epoch - time.time())

    def __call__(self) -> float:
        return time.perf_counter() - self.t0


class StopFlag:
    """Set by SIGINT/SIGTERM, by the launcher's token disappearing, or by hand."""

    def __init__(self) -> None:
        self._event = threading.Event()

    def install(self) -> None:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: self._event.set())

    def set(self) -> None:
        self._event.set()

    def is_set(self) -> bool:
        return self._event.is_set()


class NodeRunner:
    """One realtime cycle of a node: poll, read, step, stamp, publish; stats and trace."""

    def __init__(
        self, node: Node, bus: ZenohBus, inbox: Inbox, clock: RunClock, loop: RateLoop,
        phase_s: float = 0.0,
    ) -> None:
        self.node, self.bus, self.inbox, self.clock, self.loop = node, bus, inbox, clock, loop
        self.phase_s = phase_s  # this loop's cycles run at phase_s + k / rate
        self.stats = loop.stats
        self._keys: dict[str, str] = {}
        self._seq: dict[str, int] = {}
        self._stats_key = stats_key(node.name)
        self._stats_seq = 0
        self._next_stats = STATS_EVERY_S
        self._n_faults = 0
        self._e2e_key = TRACE_END[1] if node.name == TRACE_END[0] else None
        self._e2e_seq = -1

    def cycle(self, k: int, t_k: float) -> None:
        t_k += self.phase_s
        now = self.clock()
        self.bus.poll(now)
        inputs = self.inbox.read(now, self.loop.lateness_s)
        outputs = self.node.step(t_k, inputs)
        for stream, msg in outputs.items():
            self._publish(stream, msg, t_k, inputs)
        self._account(inputs, now)
        if len(self.inbox.faults) > self._n_faults:
            for fault in list(self.inbox.faults.values())[self._n_faults:]:
                log.warning("%s: input fault: %s", self.node.name, fault)
            self._n_faults = len(self.inbox.faults)
            self.publish_stats(t_k)
        elif t_k >= self._next_stats:
            self._next_stats += STATS_EVERY_S
            self.publish_stats(t_k)

    def _publish(self, stream: str, msg: Message, t: float, inputs: dict) -> None:
        key = self._keys.get(stream)
        if key is None:
            key = self._keys[stream] = stream_key(self.node.name, stream)
        seq = self._seq[key] = self._seq.get(key, 0) + 1
        msg.seq, msg.stamp = seq, t
        origin = None
        src = TRACE.get(key)
        if src is not None:
            held = inputs.get(src)
            origin = None if held is None else self.bus.origin_of(src, held.seq)
        elif key in _TRACE_SOURCES:
            origin = t
        self.bus.publish(key, msg, origin)

    def _account(self, inputs: dict, now: float) -> None:
        lat = self.inbox.latency_s
        if lat:
            for value in lat:
                self.stats.latency.add(value)
            lat.clear()
        self.stats.dropped_decode = self.bus.dropped_decode
        self.stats.stale_inputs = self.inbox.stale_cycles()
        if self._e2e_key is not None:
            held = inputs.get(self._e2e_key)
            if held is not None and held.seq != self._e2e_seq:
                self._e2e_seq = held.seq
                origin = self.bus.origin_of(self._e2e_key, held.seq)
                if origin is not None:
                    self.stats.e2e.add(now - origin)

    def publish_stats(self, t: float) -> None:
        msg = self.stats.report({k: f.reason for k, f in self.inbox.faults.items()})
        counters = self.inbox.counters()
        for name in ("duplicates", "reordered", "gaps", "resyncs"):
            setattr(msg, name, sum(c[name] for c in counters.values()))
        rejected = {f"{key}: {reason}": n for (key, reason), n in self.bus.rejected.items()}
        rejected.update((f"{key}: {FUTURE_STAMP}", c["future"])
                        for key, c in counters.items() if c["future"])
        msg.rejected = rejected
        self._stats_seq += 1
        msg.seq, msg.stamp = self._stats_seq, t
        self.bus.publish(self._stats_key, msg)


def loop_phase_s(role: str, scenario: Scenario) -> float:
    """When in each master period a role's cycles run: the slave half a period after the rest.

    All loops tick on one shared schedule; an object command the master sends at cycle k
    reaches the slave about half a master period later, so a slave ticking with the master
    would catch it at its next mapping cycle only by a hair and otherwise a whole slave
    period (5 ms at 200 Hz) later. Half a period of phase makes the slave's mapping cycle
    see the command it was sent for (the end-to-end latency target, docs/runtime.md).
    """
    return 0.5 / scenario.configs.master.rate_hz if role == "slave" else 0.0


def run_node(
    node: Node, scenario: Scenario, session: str, zconf: ZenohConfig, stop: StopFlag,
    priority: int = 0,
) -> int:
    """Run one stepping node from the shared start to the scenario's end (or a stop)."""
    clock = RunClock()
    network = scenario.network
    bus = ZenohBus(session, zconf, network, scenario.scenario.seed)
    try:
        inbox = Inbox(node.subscriptions, network, track_latency=True)
        for key in node.subscriptions:
            bus.subscribe(key, inbox.offer)
        bus.watch_liveliness(_liveliness_handler(stop, inbox.set_lost))
        if not _linked_to_the_run(bus, session, node.name, stop):
            return ExitCode.OK if stop.is_set() else ExitCode.FAULT
        bus.declare_alive(node.name)
        t0_epoch = bus.wait_start(START_TIMEOUT_S, stop.is_set)
        if t0_epoch is None:
            return ExitCode.OK if stop.is_set() else _no_start(node.name)
        clock.start_at_epoch(t0_epoch)
        if priority > 0:
            # the loop preempts this process's Zenoh threads
            realtime_priority(priority + LOOP_BOOST.get(node.name, 1))
        stats = LoopStatsAccumulator(node.name, node.rate_hz)
        phase = loop_phase_s(node.name, scenario)
        loop = RateLoop(node.rate_hz, clock.t0 + phase, scenario.scenario.duration_s, stats)
        runner = NodeRunner(node, bus, inbox, clock, loop, phase)
        lower_timer_slack()
        cpu0 = time.process_time()
        cycles = loop.run(runner.cycle, stop.is_set)
        runner.publish_stats(clock())
        log.info("%s: %d cycles, %.0f µs CPU per cycle (all threads)", node.name, cycles,
                 1e6 * (time.process_time() - cpu0) / max(cycles, 1))
        time.sleep(0.05)  # let the last messages leave before the session closes
        return ExitCode.OK
    finally:
        bus.close()


def run_recorder(
    scenario: Scenario, session: str, zconf: ZenohConfig, stop: StopFlag, out_dir: Path
) -> int:
    """Record every stream of the session until stopped; the MCAP is finalised on every path."""
    from teleop_app.record_tap import RecordTap
    from teleop_app.recording import (
        RECORDER_STATS,
        RECORDING,
        McapRecorder,
        recording_metadata,
    )

    clock = RunClock()
    bus = ZenohBus(session, zconf)
    # Zenoh's receive threads keep the priority they inherited (nothing is lost under load;
    # they copy each payload out of Zenoh's buffers, ZenohBus.subscribe_payloads);
    # checking and writing run below every loop and Zenoh thread of the run but above
    # ordinary processes: as an ordinary thread a busy host (a test suite beside the run)
    # starved it until a short run's recording held none of the master's forces
    if not realtime_priority(WRITER_RT_PRIORITY):
        ordinary_priority()
    recorder = McapRecorder(out_dir / RECORDING, recording_metadata(scenario, "realtime"))
    try:
        tap = RecordTap(recorder, lambda t_receipt: t_receipt - clock.t0)
        bus.subscribe_payloads(tap)
        bus.watch_liveliness(_liveliness_handler(stop, lambda node, lost: None))
        if not _linked_to_the_run(bus, session, RECORDER, stop):
            return ExitCode.OK if stop.is_set() else ExitCode.FAULT
        bus.declare_alive(RECORDER)
        t0_epoch = bus.wait_start(START_TIMEOUT_S, stop.is_set)
        if t0_epoch is None:
            return ExitCode.OK if stop.is_set() else _no_start("recorder")
        clock.start_at_epoch(t0_epoch)
        cpu0, wall0 = time.process_time(), time.perf_counter()
        while not stop.is_set():
            time.sleep(0.005)
            bus.poll(clock())
            recorder.flush()
        bus.poll(clock())
        stats = tap.metadata(bus.rejected)
        recorder.metadata(RECORDER_STATS, stats)
        log.info("recorder: %d messages, %s refused, %.0f %% of a core", recorder.count,
                 stats["refused"],
                 100 * (time.process_time() - cpu0) / max(time.perf_counter() - wall0, 1e-9))
        return ExitCode.OK
    finally:
        try:
            recorder.close()
        finally:
            bus.close()


def _liveliness_handler(stop: StopFlag, set_lost: Callable[[str, bool], None]):
    def on_liveliness(node: str, alive: bool) -> None:
        if node == LAUNCHER:
            if not alive:
                log.warning("the launcher is gone: stopping")
                stop.set()
        else:
            set_lost(node, not alive)

    return on_liveliness


def _linked_to_the_run(bus: ZenohBus, session: str, role: str, stop: StopFlag) -> bool:
    """Wait for a link to every other process of the run (teleop_app.bus.mesh); False (and
    the missing ones logged) if they are not all there within START_TIMEOUT_S or on a stop."""
    peers = peers_of(session, role)
    t0 = time.perf_counter()
    missing = bus.wait_for_peers(peers, START_TIMEOUT_S, stop.is_set)
    log.info("%s: linked to %d of the run's %d other processes in %.3f s", role,
             len(peers) - len(missing), len(peers), time.perf_counter() - t0)
    if missing and not stop.is_set():
        log.error("%s: no Zenoh link to %s within %.0f s", role,
                  ", ".join(sorted(peers[z] for z in missing)), START_TIMEOUT_S)
    return not missing


def _no_start(role: str) -> int:
    log.error("%s: no start from a launcher within %.0f s", role, START_TIMEOUT_S)
    return ExitCode.FAULT


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("role", choices=ROLES, help="which process of the run this is")
    parser.add_argument("--scenario", required=True, type=Path, help="scenario TOML file")
    parser.add_argument("--session", required=True, help="run name: teleop/<session>/...")
    parser.add_argument("--set", action="append", default=[], metavar="TABLE.KEY=VALUE",
                        help="override a scenario key (repeatable)")
    parser.add_argument("--out", type=Path, default=Path("."), help="recorder output directory")
    parser.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                        help="Zenoh listen endpoint (default tcp/127.0.0.1:0)")
    parser.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                        help="Zenoh endpoint to connect to, e.g. the launcher's")
    parser.add_argument("--credentials", type=Path, default=None, metavar="FILE",
                        help="the run's credentials (0600; the launcher passes them): the "
                             "node joins the run as the user of its role")
    parser.add_argument("--rt-priority", type=int, default=None, metavar="N",
                        help=f"SCHED_FIFO priority (default {DEFAULT_RT_PRIORITY}, recorder "
                             f"{RT_PRIORITY['recorder']}; 0 = ordinary process)")


def main(args: argparse.Namespace) -> int:
    from teleop_app.scenario import load_scenario

    root = logging.getLogger()
    root.setLevel(min(root.level, logging.INFO))  # a node's few INFO lines go to its log
    scenario = load_scenario(args.scenario, args.set)
    auth = None if args.credentials is None else load_credentials(args.credentials, args.role)
    zconf = ZenohConfig.of_run(args.session, auth, tuple(args.listen) or ZenohConfig.listen,
                               tuple(args.connect), role=args.role)
    stop = StopFlag()
    stop.install()
    priority = args.rt_priority
    if priority is None:
        priority = RT_PRIORITY.get(args.role, DEFAULT_RT_PRIORITY)
    if args.role == "recorder":
        realtime_priority(priority)
        return run_recorder(scenario, args.session, zconf, stop, args.out)
    from teleop_app.system import build_node

    node = build_node(args.role, scenario)
    gc.collect()
    gc.freeze()  # the node's long-lived objects never cost a collection inside the loop
    realtime_priority(priority)  # after the (slow) build, before Zenoh starts its threads
    return run_node(node, scenario, args.session, zconf, stop, priority)
