"""Realtime supervisor (``teleop run --realtime``): one OS process per node over Zenoh.

1. Validate the scenario here (an invalid one never starts a process: InputError, exit 2).
2. Issue the run's credentials (teleop_app.bus.credentials: one user per process, a 0600
   file in a private 0700 directory, removed at the end) and open the launcher's Zenoh
   session, listening on a free loopback port: the hub every node connects to. Each local
   node also listens on a port of its own and connects to the nodes started before it, and
   shows itself only once it is linked to every process of the run (teleop_app.bus.mesh;
   gossip links a node started by hand elsewhere; no multicast scouting). Every link is
   authenticated against the credentials, and a user's messages under another user's keys
   are dropped.
3. Start ``teleop node ROLE ...`` per role (``ps`` shows which is which), each in its own
   process group with its log in ``DIR/logs/ROLE.log``; the recorder writes
   ``DIR/recording.mcap``. With ``dashboard=True`` also ``teleop dashboard --session``.
4. Start barrier: once every role's liveliness token is present, announce a shared start time
   ``START_MARGIN_S`` ahead (epoch seconds); every node's clock counts from it.
5. Watch until the scenario's end: a token lost, a process exiting early, or a node
   reporting a stale input (``LoopStats.faults``) is a fault naming the node. The run then
   goes on ``FAULT_TAIL_S`` (nodes see ``None``: the master fades its forces, the slave
   holds) before the shutdown, and the result is exit code 3.
6. Shutdown, on every path (end, fault, Ctrl-C, an exception): SIGTERM to the nodes, then to
   the recorder (which finalises the MCAP after the nodes are gone), SIGKILL to whatever is
   left after a timeout. Nodes also stop by themselves when the launcher's token disappears,
   so even a killed launcher leaves no process behind.
"""

from __future__ import annotations

import contextlib
import logging
import os
import secrets
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import IO, NamedTuple

from contract.errors import ExitCode, InputError
from contract.messages import LoopStats
from contract.streams import RECORDER, ROLES, STEPPING_ROLES, stats_key
from teleop_app.bus.credentials import issue
from teleop_app.bus.credentials import load as load_credentials
from teleop_app.bus.mesh import LAUNCHER, local_endpoints
from teleop_app.bus.zenoh_bus import ZenohBus, ZenohConfig
from teleop_app.faults import FAULT_TAIL_S, Fault
from teleop_app.recording import RECORDING

log = logging.getLogger(__name__)

#: the processes in start order: the recorder first, so it records from the start
START_ORDER = (RECORDER, *STEPPING_ROLES)
START_TIMEOUT_S = 60.0
START_MARGIN_S = 0.3
END_SLACK_S = 0.1  # a node leaving this close to the end has simply finished
EXIT_GRACE_S = 5.0
STOP_TIMEOUT_S = 5.0


class RealtimeResult(NamedTuple):
    """How a realtime run ended; ``loop_stats`` holds each node's last (whole-run) stats."""

    exit_code: int
    message: str
    loop_stats: dict[str, LoopStats]
    fault: Fault | None
    recording: Path
    session: str
    exit_codes: dict[str, int | None]  # per role, None = had to be killed
    wall_s: float


def free_loopback_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def teleop_command() -> list[str]:
    """The ``teleop`` console script next to this interpreter, else ``python -m``."""
    script = Path(sys.executable).with_name("teleop")
    return [str(script)] if script.exists() else [sys.executable, "-m", "teleop_app.cli"]


def node_command(
    role: str, scenario_path: Path, overrides: Sequence[str], session: str, out_dir: Path,
    connect: Sequence[str], credentials: Path, listen: str | None = None,
) -> list[str]:
    sets = [arg for item in overrides for arg in ("--set", item)]
    endpoints = [*(("--listen", listen) if listen else ()),
                 *(arg for endpoint in connect for arg in ("--connect", endpoint))]
    return [*teleop_command(), "node", role, "--scenario", str(scenario_path), "--session",
            session, *sets, "--out", str(out_dir), *endpoints, "--credentials",
            str(credentials)]


class _Watch:
    """What the launcher has seen: tokens, each node's latest LoopStats, the first fault."""

    def __init__(self) -> None:
        self.alive: set[str] = set()
        self.stats: dict[str, LoopStats] = {}
        self.fault: Fault | None = None
        self.t_end = float("inf")  # perf_counter time of the scenario's end

    def set_fault(self, fault: Fault) -> None:
        if self.fault is None:
            self.fault = fault
            log.warning("fault: %s", fault)

    def on_liveliness(self, node: str, alive: bool) -> None:
        if alive:
            self.alive.add(node)
        elif node in self.alive:
            self.alive.discard(node)
            if node in ROLES and time.perf_counter() < self.t_end - END_SLACK_S:
                self.set_fault(Fault(node, "", "liveliness lost"))

    def on_stats(self, key: str, msg: object, t: float) -> None:
        if not isinstance(msg, LoopStats):
            return
        self.stats[msg.node] = msg
        if time.perf_counter() >= self.t_end - END_SLACK_S:
            return  # nodes finishing a few ms apart see each other leave: not a fault
        for stale_key, reason in msg.faults.items():
            self.set_fault(Fault(stale_key.split("/", 1)[0], stale_key,
                                 f"{reason}, seen by '{msg.node}'"))


def run_realtime(
    scenario_path: str | Path,
    overrides: Sequence[str] = (),
    out_dir: str | Path = "runs/latest",
    session: str | None = None,
    dashboard: bool = False,
    on_started: Callable[[dict[str, subprocess.Popen]], None] | None = None,
    listen: str | None = None,
    remote_roles: Sequence[str] = (),
    credentials: Path | None = None,
) -> RealtimeResult:
    """Run a scenario as one process per node; see the module docstring.

    ``listen`` is the launcher's Zenoh endpoint every node connects to (default: a free
    loopback port). ``remote_roles`` are started by hand elsewhere (``teleop node ROLE
    --connect <listen>``, e.g. the slave on another machine): the launcher waits for their
    tokens and watches them like its own; they need the run's credentials, so a run with
    remote roles takes a ``credentials`` file made beforehand (``teleop credentials``) and
    copied to the other host (docs/security.md); otherwise fresh ones are issued and removed
    at the end. ``on_started(processes)`` is called once the clock has started (tests use it
    to look at or kill processes).
    """
    from teleop_app.scenario import load_scenario

    scenario = load_scenario(scenario_path, overrides)  # InputError before any process
    compile_kernels_once()
    scenario_path, out_dir = Path(scenario_path).resolve(), Path(out_dir).resolve()
    unknown = sorted(set(remote_roles) - set(ROLES))
    if unknown:
        raise InputError(f"remote roles {unknown}: not roles of a run ({', '.join(ROLES)})")
    session = session or f"run{os.getpid()}x{secrets.token_hex(3)}"
    (out_dir / "logs").mkdir(parents=True, exist_ok=True)
    if remote_roles and credentials is None:
        raise InputError(f"remote roles {sorted(remote_roles)} need the run's credentials "
                         "file on both hosts: make one with `teleop credentials --out FILE`")
    hub = listen or f"tcp/127.0.0.1:{free_loopback_port()}"
    watch = _Watch()
    procs: dict[str, subprocess.Popen] = {}
    logs: list[IO] = []
    wall0 = time.perf_counter()
    message = ""
    with contextlib.ExitStack() as cleanup:
        if credentials is None:  # fresh ones, in a private (0700) directory removed at the end
            credentials = issue(Path(cleanup.enter_context(tempfile.TemporaryDirectory(
                prefix="teleop-credentials-", ignore_cleanup_errors=True))))
        auth = load_credentials(Path(credentials), LAUNCHER)
        bus = ZenohBus(session, ZenohConfig.of_run(session, auth, listen=(hub,), role=LAUNCHER))
        try:
            bus.watch_liveliness(watch.on_liveliness)
            for role in STEPPING_ROLES:
                bus.subscribe(stats_key(role), watch.on_stats)
            bus.declare_alive(LAUNCHER)
            local = [r for r in START_ORDER if r not in remote_roles]
            endpoints = local_endpoints(hub, local, {r: free_loopback_port() for r in local})
            for role in local:
                procs[role] = _spawn(
                    node_command(role, scenario_path, overrides, session, out_dir,
                                 endpoints[role].connect, credentials, endpoints[role].listen),
                    out_dir / "logs" / f"{role}.log", logs,
                )
            if dashboard:  # linked to every local process, not left to gossip
                reach = [a for r in local for a in ("--connect", endpoints[r].reach)]
                procs["dashboard"] = _spawn(
                    [*teleop_command(), "dashboard", "--session", session, "--connect", hub,
                     *reach, "--credentials", str(credentials)],
                    out_dir / "logs" / "dashboard.log", logs,
                )
            try:
                if _wait_ready(bus, watch, procs):
                    t0_epoch = time.time() + START_MARGIN_S
                    t0 = time.perf_counter() + START_MARGIN_S
                    watch.t_end = t0 + scenario.scenario.duration_s
                    _announce(bus, t0_epoch, t0)
                    log.info("session %s started: %s", session, " ".join(START_ORDER))
                    if on_started is not None:
                        on_started(dict(procs))
                    _watch_run(bus, watch, procs)
                if watch.fault is not None:
                    _poll_for(bus, FAULT_TAIL_S)
            except KeyboardInterrupt:
                message = "interrupted"
        finally:
            exit_codes = _shutdown(procs, bus, watch)
            bus.close()
            for f in logs:
                f.close()
    if watch.fault is not None:
        code, message = ExitCode.FAULT, f"runtime fault: {watch.fault}"
    elif message:
        code = ExitCode.INTERRUPTED
    else:
        code, message = ExitCode.OK, "ok"
    return RealtimeResult(code, message, dict(watch.stats), watch.fault,
                          out_dir / RECORDING, session, exit_codes,
                          time.perf_counter() - wall0)


def compile_kernels_once() -> None:
    """On a cold kernel cache (a new install or an edited source tree), compile every kernel
    here once (``warm_up_all``), so the node processes load them instead of all compiling the
    same kernels at once on two cores (~4x slower)."""
    from mapping.jit import cache_is_cold, warm_up_all

    if cache_is_cold():
        log.warning("compiling the numba kernels once (new install or edited source): ~30 s")
        warm_up_all()


def _spawn(cmd: list[str], log_path: Path, logs: list[IO]) -> subprocess.Popen:
    f = log_path.open("wb")
    logs.append(f)
    return subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=f, stderr=subprocess.STDOUT,
                            start_new_session=True)


def _early_exit(procs: dict[str, subprocess.Popen], watch: _Watch) -> bool:
    for role, proc in procs.items():
        rc = proc.poll()
        if rc is not None and role in ROLES:
            watch.set_fault(Fault(role, "", f"process exited with code {rc} "
                                            f"(see logs/{role}.log)"))
            return True
    return False


def _wait_ready(bus: ZenohBus, watch: _Watch, procs: dict[str, subprocess.Popen]) -> bool:
    deadline = time.perf_counter() + START_TIMEOUT_S
    while not set(ROLES) <= watch.alive:
        bus.poll(0.0)
        if _early_exit(procs, watch):
            return False
        if time.perf_counter() > deadline:
            missing = sorted(set(ROLES) - watch.alive)
            watch.set_fault(Fault(missing[0], "", f"not alive within {START_TIMEOUT_S:g} s"))
            return False
        time.sleep(0.01)
    return True


def _announce(bus: ZenohBus, t0_epoch: float, t0: float) -> None:
    """Repeat the start time until it is reached (a node takes the first it hears)."""
    while time.perf_counter() < t0 - 0.05:
        bus.announce_start(t0_epoch)
        time.sleep(0.05)


def _watch_run(bus: ZenohBus, watch: _Watch, procs: dict[str, subprocess.Popen]) -> None:
    stepping = [procs[r] for r in STEPPING_ROLES if r in procs]
    while watch.fault is None:
        now = time.perf_counter()
        bus.poll(0.0)
        if now < watch.t_end - END_SLACK_S:
            if _early_exit(procs, watch):
                return
        elif all(p.poll() is not None for p in stepping):
            bad = {r: p.returncode for r, p in procs.items() if r in ROLES and p.returncode}
            if bad:
                role, rc = next(iter(bad.items()))
                watch.set_fault(Fault(role, "", f"process exited with code {rc} "
                                                f"(see logs/{role}.log)"))
            bus.poll(0.0)
            return
        elif now > watch.t_end + EXIT_GRACE_S:
            late = [r for r, p in procs.items() if r in ROLES and p.poll() is None]
            watch.set_fault(Fault(late[0], "", "still running after the scenario's end"))
            return
        time.sleep(0.002)


def _poll_for(bus: ZenohBus, seconds: float) -> None:
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        bus.poll(0.0)
        time.sleep(0.005)


def _stop(procs: Sequence[subprocess.Popen]) -> None:
    for p in procs:
        if p.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                p.send_signal(signal.SIGTERM)
                p.send_signal(signal.SIGCONT)  # a frozen (SIGSTOPped) process must see it
    deadline = time.perf_counter() + STOP_TIMEOUT_S
    for p in procs:
        try:
            p.wait(max(0.0, deadline - time.perf_counter()))
        except subprocess.TimeoutExpired:
            log.warning("pid %d did not stop: killing it", p.pid)
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGKILL)
            p.wait()


def _shutdown(
    procs: dict[str, subprocess.Popen], bus: ZenohBus, watch: _Watch
) -> dict[str, int | None]:
    """Nodes first, the recorder last (it finalises the MCAP); never leaves a process."""
    watch.t_end = 0.0  # from here on a node going away is the shutdown, not a fault
    try:
        _stop([p for r, p in procs.items() if r != "recorder"])
        _poll_for(bus, 0.05)
        _stop([p for r, p in procs.items() if r == "recorder"])
    except KeyboardInterrupt:
        for p in procs.values():
            if p.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(p.pid, signal.SIGKILL)
                p.wait()
    return {role: p.returncode for role, p in procs.items()}
