"""Zenoh bus for the realtime runner (eclipse-zenoh 1.x, peer mode).

Key expressions ``teleop/<session>/<node>/<stream>`` carry JSON messages; the attachment
carries the trace origin (see ``node_process``). Liveliness tokens ``teleop/<session>/<node>``
mark each process (the launcher's is ``launcher``); the launcher's start announcement goes
on ``teleop/<session>/launcher/control/start`` (outside ``*/*``).

Data subscribers use Zenoh FIFO channels, so a sample waits in Zenoh's own (Rust) queue and
Zenoh's threads never need the GIL (a Python callback would contend with the rate loop for
it); ``poll(t)`` drains them without blocking, decodes, impairs and runs the handlers in the
caller's thread, with ``t`` as the receipt time (when the loop sees the message). The rare
liveliness and start events use short callbacks that only store what came.
Every session is closed by ``close()``, which each process calls on every exit path (an
unclosed session with a callback subscriber keeps the interpreter from exiting).
"""

from __future__ import annotations

import collections
import json
import logging
import threading
import time
from collections.abc import Callable, Collection
from dataclasses import dataclass

import zenoh

from contract.messages import DecodeError, Message, decode
from contract.streams import BY_KEY, IMPAIRED, NOT_A_STREAM, WRONG_TYPE
from teleop_app.bus.base import Bus, DelayLine, Handler
from teleop_app.bus.credentials import Credentials, access_control
from teleop_app.bus.mesh import LAUNCHER, run_zid
from teleop_app.faults import CLOCK_SKEW_S
from teleop_app.impairment import Impairment, NetworkConfig

log = logging.getLogger(__name__)

_ORIGINS_KEPT = 256  # trace origins remembered per stream (covers any delay line)
_QUEUE = 1 << 16  # samples a subscriber's channel holds before Zenoh waits
#: payloads the recorder's tap holds before it refuses more: 47 s of a full run, ~130 MB
PAYLOAD_BACKLOG = 1 << 18
BACKLOG_FULL = "backlog full"
#: a start announcement is accepted only this close to now (the launcher announces 0.3 s
#: ahead; two hosts' clocks must agree to within it)
START_WINDOW_S = CLOCK_SKEW_S

PayloadHandler = Callable[[str, bytes, float], None]
"""``handler(key, payload, t)``: a tap of the bytes as received."""
LivelinessHandler = Callable[[str, bool], None]
"""``handler(node, alive)`` for every liveliness token that appears or disappears."""


@dataclass(frozen=True)
class ZenohConfig:
    """Where a process listens and whom it connects to; loopback, no multicast by default.

    ``lease_ms`` is the transport lease: a frozen (not killed) peer is seen as gone after it
    (Zenoh's default is 10 s); a killed one is seen at once (its link closes). 5 s: a process
    starved for a second on a busy host (two runs on two cores starved the recorder's
    keep-alives past a 1 s lease) keeps its token; a frozen stepping node is caught sooner
    by its streams' staleness (teleop_app.faults). ``mode`` is Zenoh's (``peer`` or
    ``client``, which does not listen); with ``auth`` the process authenticates as that user
    and a peer accepts links only from the users of the credentials' dictionary; ``acl`` is
    Zenoh's access-control section (teleop_app.bus.credentials).
    """

    listen: tuple[str, ...] = ("tcp/127.0.0.1:0",)
    connect: tuple[str, ...] = ()
    multicast_scouting: bool = False
    lease_ms: int = 5000
    mode: str = "peer"
    auth: Credentials | None = None
    acl: dict | None = None
    zid: str | None = None  # the session's Zenoh id (teleop_app.bus.mesh.run_zid); None: random
    gossip: bool = True  # False: links only to and from the configured endpoints

    def to_zenoh(self) -> zenoh.Config:
        conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps(self.mode))
        if self.zid is not None:
            conf.insert_json5("id", json.dumps(self.zid))
        listen = [] if self.mode == "client" else list(self.listen)
        conf.insert_json5("listen/endpoints", json.dumps(listen))
        conf.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
        conf.insert_json5("scouting/multicast/enabled", json.dumps(self.multicast_scouting))
        conf.insert_json5("scouting/gossip/enabled", json.dumps(self.gossip))
        conf.insert_json5("transport/link/tx/lease", str(int(self.lease_ms)))
        conf.insert_json5("transport/link/tx/keep_alive", "4")
        if self.auth is not None:
            conf.insert_json5("transport/auth/usrpwd", json.dumps({
                "user": self.auth.user, "password": self.auth.password,
                "dictionary_file": str(self.auth.dictionary)}))
        if self.acl is not None:
            conf.insert_json5("access_control", json.dumps(self.acl))
        return conf

    @classmethod
    def of_run(cls, session: str, auth: Credentials | None,
               listen: tuple[str, ...] = ("tcp/127.0.0.1:0",),
               connect: tuple[str, ...] = (), role: str | None = None) -> ZenohConfig:
        """A process of a run: a peer authenticated as ``auth``'s user, with the run's access
        control; without credentials, an open peer (a bus of a test). With ``role``, the
        process's Zenoh id is the run's id of that role (teleop_app.bus.mesh)."""
        zid = None if role is None else run_zid(session, role)
        if auth is None:
            return cls(listen=listen, connect=connect, zid=zid)
        return cls(listen=listen, connect=connect, auth=auth, acl=access_control(session),
                   zid=zid)


def _prefix(session: str) -> str:
    if not session or any(c in session for c in "/*$?#@ "):
        raise ValueError(f"session name {session!r} must be one non-empty key chunk")
    return f"teleop/{session}/"


class ZenohBus(Bus):
    """The Zenoh session of one process under ``teleop/<session>/``."""

    def __init__(
        self,
        session: str,
        config: ZenohConfig | None = None,
        network: NetworkConfig | None = None,
        seed: int = 0,
    ) -> None:
        self.prefix = _prefix(session)
        self.network = network or NetworkConfig()
        self.seed = seed
        #: payloads refused on arrival by (stream key, DecodeError.reason)
        self.rejected: collections.Counter[tuple[str, str]] = collections.Counter()
        self._zs = zenoh.open((config or ZenohConfig()).to_zenoh())
        self._closed = False
        self._subscribers: list[zenoh.Subscriber] = []
        self._live: collections.deque = collections.deque()
        self._handlers: dict[str, list[tuple[Handler, Impairment | None]]] = {}
        self._tap_messages: Handler | None = None
        self._tap_payloads: PayloadHandler | None = None
        self._backlog: collections.deque[tuple[str, bytes, float]] = collections.deque()
        self._live_handlers: list[LivelinessHandler] = []
        self._line = DelayLine()
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._declared: list = []
        self._origins: dict[str, dict[int, float]] = {}  # key -> seq -> trace origin
        self._started = threading.Event()
        self._t0_epoch: float | None = None

    # --- data ------------------------------------------------------------------------------

    def publish(self, key: str, msg: Message, origin: float | None = None) -> None:
        """Put ``msg`` on ``teleop/<session>/<key>``; ``origin`` travels as the attachment."""
        pub = self._publishers.get(key)
        if pub is None:
            # batched (not express): a third of the CPU per put, lower latency under load
            pub = self._publishers[key] = self._zs.declare_publisher(
                self.prefix + key, congestion_control=zenoh.CongestionControl.DROP
            )
        attachment = None if origin is None else repr(origin).encode()
        pub.put(msg.encode(), attachment=attachment)

    def _declare(self, key_expr: str) -> None:
        sub = self._zs.declare_subscriber(key_expr, zenoh.handlers.FifoChannel(_QUEUE))
        self._subscribers.append(sub)
        self._declared.append(sub)

    def subscribe(self, key: str, handler: Handler) -> None:
        if self._tapped:
            raise RuntimeError("a tap of every stream is a bus's only subscription")
        if key not in self._handlers:
            self._handlers[key] = []
            self._declare(self.prefix + key)
        impaired = key in IMPAIRED and not self.network.is_ideal
        imp = Impairment(self.network, self.seed, key) if impaired else None
        self._handlers[key].append((handler, imp))

    def subscribe_all(self, handler: Handler) -> None:
        """Every data stream of the session, decoded and unimpaired (the dashboard's tap)."""
        self._only_tap()
        self._declare(self.prefix + "*/*")
        self._tap_messages = handler

    def subscribe_payloads(self, handler: PayloadHandler) -> None:
        """Every data stream of the session as the bytes that came, undecoded (the recorder's
        tap: it stores them, contract.envelope): ``poll`` calls ``handler(key, payload,
        t_receipt)``, ``t_receipt`` the ``perf_counter`` time at which Zenoh handed it over.

        Unlike the other subscriptions this one copies each sample out in Zenoh's receive
        thread (a short callback): a sample waiting in Zenoh's own queue holds its whole
        receive buffer (about 20 kB a sample here: a recorder 4 s behind held 400 MB), a copied
        payload only its bytes. At most ``PAYLOAD_BACKLOG`` wait; beyond that a payload is
        refused (``rejected``, "backlog full").
        """
        self._only_tap()
        backlog, cut, clock = self._backlog, len(self.prefix), time.perf_counter

        def on_sample(sample: zenoh.Sample) -> None:
            key = str(sample.key_expr)[cut:]
            if len(backlog) < PAYLOAD_BACKLOG:
                backlog.append((key, sample.payload.to_bytes(), clock()))
            else:
                self.rejected[key, BACKLOG_FULL] += 1

        self._declared.append(self._zs.declare_subscriber(self.prefix + "*/*", on_sample))
        self._tap_payloads = handler

    @property
    def dropped_decode(self) -> int:
        """Payloads refused on arrival, all streams and reasons."""
        return self.rejected.total()

    @property
    def _tapped(self) -> bool:
        return self._tap_messages is not None or self._tap_payloads is not None

    def _only_tap(self) -> None:
        if self._handlers or self._tapped:
            raise RuntimeError("a tap of every stream is a bus's only subscription")

    def poll(self, t: float) -> int:
        if self._tap_payloads is not None:
            n = self._poll_payloads(self._tap_payloads)  # with their own receipt times
        else:
            n = self._poll_messages(t)
        n += self._line.deliver_due(t)
        while self._live:
            node, alive = self._live.popleft()
            for live_handler in self._live_handlers:
                live_handler(node, alive)
        return n

    def _poll_payloads(self, tap: PayloadHandler) -> int:
        n, backlog = 0, self._backlog
        while backlog:
            tap(*backlog.popleft())
            n += 1
        return n

    def _poll_messages(self, t: float) -> int:
        n, cut = 0, len(self.prefix)
        for sub in self._subscribers:
            while (sample := sub.try_recv()) is not None:
                key = str(sample.key_expr)[cut:]
                try:
                    stream = BY_KEY.get(key)
                    if stream is None:
                        raise DecodeError(f"{key} is not a stream of the run", NOT_A_STREAM)
                    msg = decode(sample.payload.to_bytes())
                    if type(msg) is not stream.type:
                        raise DecodeError(f"{msg.TYPE} is not a message of stream {key}",
                                          WRONG_TYPE)
                except DecodeError as exc:
                    self.rejected[key, exc.reason] += 1
                    log.debug("dropped a payload on %s: %s", key, exc)
                    continue
                if sample.attachment is not None:
                    self._note_origin(key, msg.seq, sample.attachment.to_bytes())
                if self._tap_messages is not None:
                    self._tap_messages(key, msg, t)
                    n += 1
                for handler, imp in self._handlers.get(key, ()):
                    if imp is None:
                        handler(key, msg, t)
                        n += 1
                    else:
                        self._line.offer(key, msg, t, imp, handler)
        return n

    def _note_origin(self, key: str, seq: int, attachment: bytes) -> None:
        try:
            origin = float(attachment)
        except ValueError:
            return
        seen = self._origins.setdefault(key, {})
        seen[seq] = origin
        if len(seen) > _ORIGINS_KEPT:
            del seen[next(iter(seen))]

    def origin_of(self, key: str, seq: int) -> float | None:
        """The trace origin carried by message ``seq`` of ``key``, if it had one."""
        return self._origins.get(key, {}).get(seq)

    @property
    def dropped(self) -> dict[str, int]:
        """Messages the impairment dropped, by cause."""
        return dict(self._line.dropped)

    # --- liveliness and start ----------------------------------------------------------------

    def declare_alive(self, node: str) -> None:
        """This process's liveliness token ``teleop/<session>/<node>``.

        A node first listens for the start announcement, then shows itself, so the launcher
        (which starts once every token is there) never announces to a node not listening.
        """
        if node != LAUNCHER:
            self._declared.append(
                self._zs.declare_subscriber(self.prefix + "launcher/control/start", self._on_start)
            )
        self._declared.append(self._zs.liveliness().declare_token(self.prefix + node))

    def watch_liveliness(self, handler: LivelinessHandler) -> None:
        """``handler(node, alive)`` from ``poll``, for tokens present now and every change."""
        self._live_handlers.append(handler)
        if len(self._live_handlers) == 1:
            def on_token(sample: zenoh.Sample) -> None:
                node = str(sample.key_expr)[len(self.prefix):]
                self._live.append((node, sample.kind != zenoh.SampleKind.DELETE))

            self._declared.append(self._zs.liveliness().declare_subscriber(
                self.prefix + "*", on_token, history=True
            ))

    def announce_start(self, t0_epoch: float) -> None:
        """Tell every node the shared start time (seconds since the epoch)."""
        self._zs.put(self.prefix + "launcher/control/start", json.dumps({"t0_epoch": t0_epoch}))

    def _on_start(self, sample: zenoh.Sample) -> None:
        try:
            t0_epoch = float(json.loads(sample.payload.to_bytes())["t0_epoch"])
        except (ValueError, KeyError, TypeError):
            log.warning("ignored a malformed start announcement")
            return
        offset = t0_epoch - time.time()
        if not -START_WINDOW_S <= offset <= START_WINDOW_S:  # also NaN
            log.warning("refused a start announcement %.3g s from now (the window is ±%g s)",
                        offset, START_WINDOW_S)
            return
        self._t0_epoch = t0_epoch
        self._started.set()

    def wait_for_peers(self, zids: Collection[str], timeout_s: float,
                       stop: Callable[[], bool]) -> set[str]:
        """Block until this session has a direct link to every Zenoh id in ``zids``; the ids
        still unlinked (empty: all linked) when that happens, at ``timeout_s`` or ``stop()``."""
        deadline = time.monotonic() + timeout_s
        while missing := set(zids) - {str(z) for z in self._zs.info.peers_zid()}:
            if stop() or time.monotonic() > deadline:
                return missing
            time.sleep(0.01)
        return missing

    def wait_start(self, timeout_s: float, stop: Callable[[], bool]) -> float | None:
        """Block until the launcher's start time (epoch s) arrives; None on timeout/``stop()``."""
        deadline = time.monotonic() + timeout_s
        while not self._started.wait(0.02):
            if stop() or time.monotonic() > deadline:
                return None
        return self._t0_epoch

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        for entity in [*self._publishers.values(), *self._declared]:
            try:
                entity.undeclare()
            except zenoh.ZError:
                log.debug("undeclare failed during close", exc_info=True)
        self._zs.close()

