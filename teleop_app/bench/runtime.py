"""Runtime bench: raw Zenoh round trip, lockstep real-time factor, the realtime system.

- ``zenoh ping-pong``: a 220-byte payload between this process and a spawned one over a
  loopback peer link (the middleware's own cost, no product code in the loop);
- ``lockstep``: the real-time factor of the lockstep runner on ``DEFAULT_SCENARIO``, bare
  and with the MCAP recording ``teleop run --lockstep`` writes, and where the wall time of a
  recorded run goes (each node's ``step``, the recorder, the runner and bus);
- ``realtime``: ``teleop run --realtime`` of the same scenario (every node its own
  process): master-loop period error p50/p99/p99.9 and late share, and the end-to-end
  latency from a thumb-device sample to the force it causes at the thumb (traced through
  master -> slave -> master), beside its target of 2 slave periods + 1 ms.
"""

from __future__ import annotations

import multiprocessing
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

DEFAULT_SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "squeeze.toml"
PAYLOAD = b"x" * 220  # about one DeviceState as JSON


def _pong(endpoint: str, key: str, ready: Any) -> None:
    """Echo every ping back from the main thread (a blocking receive, no Zenoh callback)."""
    import zenoh

    from teleop_app.bus.zenoh_bus import ZenohConfig

    session = zenoh.open(ZenohConfig(connect=(endpoint,)).to_zenoh())
    try:
        sub = session.declare_subscriber(f"{key}/ping")
        pub = session.declare_publisher(f"{key}/pong")
        ready.set()
        for sample in sub:
            if sample.payload.to_bytes() == b"stop":
                break
            pub.put(sample.payload)
    finally:
        session.close()


def zenoh_ping_pong(n: int) -> dict[str, Any]:
    """Round-trip time of ``n`` pings to a second process over loopback (µs)."""
    import zenoh

    from teleop_app.bus.zenoh_bus import ZenohConfig
    from teleop_app.launcher import free_loopback_port

    endpoint, key = f"tcp/127.0.0.1:{free_loopback_port()}", "teleop_bench"
    session = zenoh.open(ZenohConfig(listen=(endpoint,)).to_zenoh())
    ctx = multiprocessing.get_context("spawn")
    ready = ctx.Event()
    proc = ctx.Process(target=_pong, args=(endpoint, key, ready), daemon=True)
    proc.start()
    try:
        sub = session.declare_subscriber(f"{key}/pong")
        pub = session.declare_publisher(f"{key}/ping")
        if not ready.wait(30):
            raise RuntimeError("the pong process did not start")
        for _ in range(100):  # warm up until the routes are in place
            pub.put(PAYLOAD)
            if sub.try_recv() is not None:
                break
            time.sleep(0.02)
        while sub.try_recv() is not None:
            pass
        rtt = np.empty(n)
        for i in range(n):
            t0 = time.perf_counter()
            pub.put(PAYLOAD)
            sub.recv()
            rtt[i] = time.perf_counter() - t0
            time.sleep(0.0005)
        pub.put(b"stop")
    finally:
        proc.join(5)
        if proc.is_alive():
            proc.kill()
        session.close()
    us = rtt * 1e6
    return {"p50_us": float(np.percentile(us, 50)), "p99_us": float(np.percentile(us, 99)), "n": n}


class _Timed:
    """Wraps a callable and adds up the wall time spent in it (bench only)."""

    def __init__(self, fn: Any) -> None:
        self.fn, self.seconds = fn, 0.0

    def __call__(self, *args: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return self.fn(*args)
        finally:
            self.seconds += time.perf_counter() - t0


def lockstep_rtf(duration_s: float, record: bool, by_part: bool = False) -> dict[str, Any]:
    """Real-time factor of the lockstep runner on the default scenario.

    ``record``: every message recorded as ``teleop run --lockstep`` does (the offloaded
    writer process); ``real_time_factor_closed`` also counts the wait for the writer to
    finish the file. ``by_part``: also the wall time spent in each node's ``step`` and in the
    recorder's ``write``, the rest being the runner and the in-memory bus (the timing adds
    well under 1 %).
    """
    from teleop_app.lockstep import run_lockstep
    from teleop_app.record_writer import OffloadedRecorder
    from teleop_app.scenario import load_scenario
    from teleop_app.system import build_nodes

    scenario = load_scenario(DEFAULT_SCENARIO, [f"scenario.duration_s={duration_s}"])
    timers: dict[str, _Timed] = {}
    with tempfile.TemporaryDirectory() as tmp:
        # as in ``teleop run --lockstep``: the writer process starts while the nodes are built
        recorder = OffloadedRecorder(Path(tmp) / "r.mcap") if record else None
        nodes = build_nodes(scenario)
        if by_part:
            for node in nodes:
                node.step = timers[node.name] = _Timed(node.step)
        on_message = recorder.write if recorder else None
        if by_part and on_message is not None:
            on_message = timers["recording"] = _Timed(on_message)
        try:
            result = run_lockstep(
                nodes,
                duration_s,
                scenario.network,
                scenario.scenario.seed,
                on_message=on_message,
            )
        finally:
            t_close = time.perf_counter()
            if recorder is not None:
                recorder.close()
            close_s = time.perf_counter() - t_close
    out = {
        "real_time_factor": result.real_time_factor,
        "real_time_factor_closed": result.duration_s / (result.wall_s + close_s),
        "sim_s": result.duration_s,
        "wall_s": result.wall_s,
        "close_s": close_s,
        "published": result.published,
    }
    if by_part:
        parts = {name: timer.seconds for name, timer in timers.items()}
        parts["runner+bus"] = result.wall_s - sum(parts.values())
        out["wall_s_by_part"] = parts
    return out


def realtime_system(duration_s: float) -> dict[str, Any]:
    """The whole realtime system on the default scenario: master loop and end-to-end."""
    from teleop_app.launcher import run_realtime
    from teleop_app.scenario import load_scenario

    scenario = load_scenario(DEFAULT_SCENARIO)
    with tempfile.TemporaryDirectory() as tmp:
        result = run_realtime(DEFAULT_SCENARIO, [f"scenario.duration_s={duration_s}"], tmp)
    stats = result.loop_stats
    master, thumb = stats.get("master"), stats.get("thumb")
    if master is None or thumb is None:
        raise RuntimeError(f"realtime run gave no loop statistics: {result.message}")
    target_ms = 2e3 / scenario.slave.rate_hz + 1.0
    return {
        "exit_code": result.exit_code,
        "message": result.message,
        "master_period_error": {
            "p50_us": 1e3 * master.period_err_p50_ms,
            "p99_us": 1e3 * master.period_err_p99_ms,
            "p999_us": 1e3 * master.period_err_p999_ms,
            "max_us": 1e3 * master.period_err_max_ms,
            "late_share": master.late_share,
            "overruns": master.overruns,
            "n": master.cycles,
        },
        "end_to_end": {
            "p50_us": 1e3 * thumb.e2e_latency_p50_ms,
            "p99_us": 1e3 * thumb.e2e_latency_p99_ms,
            "target_p99_us": 1e3 * target_ms,
            "n": thumb.cycles,
        },
        "loop_stats": {name: s.to_dict() for name, s in stats.items()},
    }


def run(quick: bool) -> dict[str, Any]:
    """The runtime section of ``teleop bench`` (see the module docstring)."""
    rtt = zenoh_ping_pong(300 if quick else 3000)
    bare = lockstep_rtf(1.0 if quick else 5.0, record=False)
    recorded = lockstep_rtf(1.0 if quick else 5.0, record=True)
    parts = lockstep_rtf(1.0 if quick else 5.0, record=True, by_part=True)["wall_s_by_part"]
    rt = realtime_system(2.0 if quick else 10.0)
    pe, e2e = rt["master_period_error"], rt["end_to_end"]
    notes = [
        f"lockstep real-time factor on {DEFAULT_SCENARIO.name}: {bare['real_time_factor']:.1f}x "
        f"bare, {recorded['real_time_factor']:.1f}x recording "
        f"({recorded['real_time_factor_closed']:.1f}x until the file is closed; target >= 10x); "
        "wall time by "
        "part: " + ", ".join(f"{name} {100 * s / sum(parts.values()):.0f} %"
                            for name, s in sorted(parts.items(), key=lambda kv: -kv[1])),
        f"realtime master loop: period error p50/p99/p99.9 = {pe['p50_us']:.0f}/"
        f"{pe['p99_us']:.0f}/{pe['p999_us']:.0f} us (target p99 <= 300 us), late share "
        f"{100 * pe['late_share']:.2f} % (target < 0.5 %); run: {rt['message']}",
        f"end-to-end thumb sample -> thumb force p99 {e2e['p99_us'] / 1e3:.2f} ms (target "
        f"{e2e['target_p99_us'] / 1e3:.1f} ms) = {e2e['p99_us'] / rtt['p99_us']:.1f}x the raw "
        f"Zenoh round trip p99 ({rtt['p99_us'] / 1e3:.2f} ms)",
    ]
    return {
        "cases": [
            {"name": "zenoh ping-pong RTT (2 processes)", **rtt},
            {"name": "realtime master period error", **pe},
            {"name": "end-to-end thumb -> thumb force", **e2e},
        ],
        "lockstep": {"bare": bare, "recording": recorded, "recording_wall_s_by_part": parts},
        "realtime": rt,
        "notes": notes,
    }
