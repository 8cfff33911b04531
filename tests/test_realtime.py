"""Realtime runner: real OS processes over Zenoh, the start barrier, faults and shutdown.

Each run is a few seconds of the shipped ``hold`` scenario; the master and devices run at
500 Hz (``--set master.rate_hz=500``) so the whole system fits beside other work on a
2-core machine. No speed is asserted here (that is ``teleop bench``), and timings only
loosely (``HOST_SLACK_S``): their exact values are the lockstep tests' (test_lockstep.py).
"""

import contextlib
import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from devices.config import MasterConfig
from teleop_app.faults import STALE_PERIODS
from teleop_app.launcher import run_realtime
from teleop_app.rate_loop import Histogram, LoopStatsAccumulator, RateLoop
from teleop_app.recording import read_recording

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "hold.toml"
MASTER_RATE_HZ, SLAVE_RATE_HZ = 500, 200  # master and devices: set below; slave: hold.toml
SETTINGS = [f"master.rate_hz={MASTER_RATE_HZ}"]
MASTER_PERIOD_S, SLAVE_PERIOD_S = 1 / MASTER_RATE_HZ, 1 / SLAVE_RATE_HZ
HOST_SLACK_S = 0.050
"""What a shared 2-core host may add to a timing here (delivery, scheduling; a loop's period
error reached 130 ms in one local full-suite run). Measured: a killed slave is seen 17-20 ms
after its last message (the 3-period staleness; liveliness then follows 15-72 ms after the
kill, under the whole system's load). Without either mechanism it would not be seen at all."""


def _cmdline(pid):
    with open(f"/proc/{pid}/cmdline", "rb") as f:
        return f.read().split(b"\0")


def _session_processes(session):
    found = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            if session.encode() in b" ".join(_cmdline(pid)):
                found.append(int(pid))
        except OSError:
            continue
    return found


def _diagnosis(result, tmp_path):
    """What a failed run left: its message, each loop's worst period and the logs' tails."""
    lines = [result.message]
    for node, st in sorted(result.loop_stats.items()):
        lines.append(f"{node}: max period error {st.period_err_max_ms:.1f} ms, "
                     f"overruns {st.overruns}, stale inputs {st.stale_inputs}")
    for log in sorted((tmp_path / "logs").glob("*.log")):
        lines += [f"--- {log.name}", *log.read_text(errors="replace").splitlines()[-8:]]
    return "\n".join(lines)


def _streams(recording):
    out = {}
    for key, msg, _ in read_recording(recording):
        out.setdefault(key, []).append(msg)
    return out


def test_histogram_percentiles_match_numpy_to_the_bin():
    rng = np.random.default_rng(0)
    values = rng.exponential(2e-4, 5000)
    h = Histogram()
    for v in values:
        h.add(v)
    for q in (50, 99, 99.9):  # the upper edge of the 10 µs bin holding the order statistic
        exact = np.quantile(values, q / 100, method="inverted_cdf")
        assert 0.0 <= h.percentile_s(q) - exact <= 1e-5
    assert h.max_s == values.max()


def test_rate_loop_steps_on_its_schedule_and_counts_cycles():
    import time

    stats = LoopStatsAccumulator("x", 200.0)
    seen = []
    loop = RateLoop(200.0, time.perf_counter() + 0.01, 0.1, stats)
    ran = loop.run(lambda k, t: seen.append((k, t)), lambda: False)
    assert ran == 20 and stats.cycles == 20
    assert seen == [(k, k / 200.0) for k in range(20)]
    assert stats.report().cycles == 20 and stats.period_err.n == 19


def test_a_short_run_is_real_processes_over_zenoh_and_leaves_none_behind(tmp_path):
    seen = {}

    def on_started(procs):
        for role, p in procs.items():
            seen[role] = (p.poll(), _cmdline(p.pid))

    result = run_realtime(SCENARIO, ["scenario.duration_s=2", *SETTINGS], tmp_path,
                          on_started=on_started)
    assert result.exit_code == 0, _diagnosis(result, tmp_path)
    assert set(seen) == {"recorder", "thumb", "index", "master", "slave"}
    for role, (rc, argv) in seen.items():
        assert rc is None  # alive when the clock started
        assert argv[argv.index(b"node") + 1] == role.encode()
    assert all(code == 0 for code in result.exit_codes.values()), result.exit_codes
    assert _session_processes(result.session) == []
    streams = _streams(result.recording)  # written by the recorder process
    for key in ("thumb/state", "index/state", "master/force_thumb", "master/object_cmd",
                "slave/object_feedback", "master/loop_stats"):
        assert streams.get(key), key
    # the master received the devices' and the slave's messages across Zenoh
    stats = result.loop_stats
    assert set(stats) == {"thumb", "index", "master", "slave"}
    master = stats["master"]
    # 2 s at 500 Hz: every cycle of the schedule ran, or was skipped behind a stall > 50 ms
    # (RateLoop counts a skipped cycle as an overrun)
    assert master.cycles <= 1000 <= master.cycles + master.overruns
    # loopback delivery is far below the host slack; the operator sample behind a thumb force
    # has at least crossed to the slave and back (half a slave period of phase, docs/runtime.md)
    assert 0.0 < master.latency_p50_ms < HOST_SLACK_S * 1e3
    e2e_ms = stats["thumb"].e2e_latency_p50_ms  # thumb sample -> slave -> thumb force
    assert SLAVE_PERIOD_S * 1e3 / 2 <= e2e_ms <= (2 * SLAVE_PERIOD_S + HOST_SLACK_S) * 1e3
    assert not stats["master"].faults
    # the recorder logs each message at its own receipt time: after the sender's stamp,
    # within a transport latency of it, never one time for a whole batch
    logged = np.array([(t, msg.stamp) for key, msg, t in read_recording(result.recording)
                       if key == "thumb/state"])
    lag = logged[:, 0] - logged[:, 1]
    assert lag.min() >= 0.0 and np.median(lag) < 0.05, (lag.min(), np.median(lag))
    assert np.unique(logged[:, 0]).size > 0.9 * len(logged)


def test_killing_the_slave_is_a_fault_forces_fade_and_the_recording_is_readable(tmp_path):
    killed = []

    def on_started(procs):
        def kill():
            os.kill(procs["slave"].pid, signal.SIGKILL)
            killed.append(True)

        threading.Timer(1.5, kill).start()

    result = run_realtime(SCENARIO, ["scenario.duration_s=4", *SETTINGS], tmp_path,
                          on_started=on_started)
    assert killed and result.exit_code == 3
    assert result.fault.node == "slave" and "'slave'" in result.message
    assert _session_processes(result.session) == []
    streams = _streams(result.recording)
    t_kill = max(m.stamp for k, ms in streams.items() if k.startswith("slave/") for m in ms)
    t_last = max(m.stamp for m in streams["master/force_thumb"])
    assert 1.4 < t_kill < t_last < t_kill + 0.5 < 4.0  # stopped soon after the fault
    telemetry = streams["master/telemetry"]
    t_seen = min(m.stamp for m in telemetry if m.stamp > t_kill and not m.feedback_fresh)
    seen = f"slave last sent at {t_kill:.3f} s, master saw it gone at {t_seen:.3f} s"
    # the master saw it by liveliness or by the 3-period staleness (the exact timing is
    # test_lockstep's: here a shared host adds delivery and scheduling delays)
    limit = STALE_PERIODS * SLAVE_PERIOD_S + 2 * MASTER_PERIOD_S + HOST_SLACK_S
    assert t_seen - t_kill <= limit, f"{seen}; {_diagnosis(result, tmp_path)}"
    # from then on the forces fade (in time, skipped cycles count) to exactly zero
    after = [m for k in ("master/force_thumb", "master/force_index") for m in streams[k]
             if m.stamp >= t_seen + MasterConfig().fade_out_s]
    assert after and all(np.linalg.norm(m.f_Nm) < 1e-9 for m in after), seen
    before = [np.linalg.norm(m.f_Nm) for m in streams["master/force_thumb"]
              if t_kill - 0.2 < m.stamp < t_kill]
    assert max(before) > 0.0  # there was a force to fade


@pytest.mark.parametrize("bad", ["network.loss=2"])
def test_an_invalid_scenario_starts_no_process(tmp_path, bad):
    from contract.errors import InputError

    with pytest.raises(InputError, match="network.loss"):
        run_realtime(SCENARIO, [bad], tmp_path)
    assert not (tmp_path / "logs").exists()


@pytest.mark.parametrize("freeze_s, fault", [(0.1, False), (0.6, True)])
def test_a_frozen_master_is_ridden_through_briefly_and_a_fault_when_longer(tmp_path, freeze_s,
                                                                           fault):
    """SIGSTOP the master station: its forces go stale at the devices at once; a 0.1 s
    freeze is ridden through (exit 0), a 0.6 s one is a fault of the run naming it (the
    floor is faults.FAULT_STALE_MIN_S = 0.25 s; its token stays, so staleness decides)."""
    def on_started(procs):
        pid = procs["master"].pid

        def thaw():
            with contextlib.suppress(ProcessLookupError):  # the launcher may have ended it
                os.kill(pid, signal.SIGCONT)

        def freeze():
            os.kill(pid, signal.SIGSTOP)
            threading.Timer(freeze_s, thaw).start()

        threading.Timer(1.0, freeze).start()

    result = run_realtime(SCENARIO, ["scenario.duration_s=3", *SETTINGS], tmp_path,
                          on_started=on_started)
    assert _session_processes(result.session) == []
    if fault:
        assert result.exit_code == 3, _diagnosis(result, tmp_path)
        assert result.fault.node == "master" and "stale" in result.fault.reason, \
            _diagnosis(result, tmp_path)
    else:
        assert result.exit_code == 0, _diagnosis(result, tmp_path)
        assert result.loop_stats["thumb"].stale_inputs > 0  # the devices saw it go stale
    streams = _streams(result.recording)  # readable either way
    stamps = np.array([m.stamp for m in streams["master/force_thumb"]])
    gap = int(np.argmax(np.diff(stamps)))
    frozen_from = stamps[gap]
    if stamps[gap + 1] - frozen_from < 0.8 * freeze_s:  # no gap that long: the fault ended it
        frozen_from = stamps[-1]
    seen = f"master silent from {frozen_from:.3f} s; {_diagnosis(result, tmp_path)}"
    assert frozen_from > 0.5, seen
    # the thumb device had no command: its watchdog (50 ms) zeroed the force on the finger
    f_thumb = [(m.stamp, float(np.linalg.norm(m.f_Nm))) for m in streams["thumb/state"]]
    held = [(t, f) for t, f in f_thumb
            if frozen_from + 0.06 < t < frozen_from + min(freeze_s, 0.25) - 0.01]
    assert held and max(f for _, f in held) == 0.0, (held, seen)
    # there was a force to zero (on a loaded host the master may have been fading and ramping
    # back in before the freeze, so no size is asserted)
    assert max(f for t, f in f_thumb if frozen_from - 0.2 < t < frozen_from) > 0.0, seen


@pytest.mark.slow
def test_two_concurrent_runs_both_finish(tmp_path):
    """Two realtime runs at once on this machine (ten node processes on two cores): both
    finish, each with its own session; their timing may suffer (exit 1), but no process
    that is alive is taken for dead (exit 3 "liveliness lost")."""
    results = {}

    def one(name):
        results[name] = run_realtime(SCENARIO, ["scenario.duration_s=3", *SETTINGS],
                                     tmp_path / name)

    threads = [threading.Thread(target=one, args=(n,)) for n in ("a", "b")]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert results["a"].session != results["b"].session
    for name, result in results.items():
        assert result.exit_code in (0, 1), f"{name}: {_diagnosis(result, tmp_path / name)}"
        assert _session_processes(result.session) == []
        assert _streams(result.recording).get("master/force_thumb"), name


def test_a_slave_killed_during_start_up_says_no_recording_was_made(tmp_path, capsys):
    """The slave is killed as soon as its process exists (it is still building its model):
    the run is a fault (exit 3) whose message says the recording holds nothing, and the
    summary names no recording."""
    import json

    from teleop_app.cli import main

    out = tmp_path / "run"
    done = threading.Event()

    def kill_the_slave():
        while not done.is_set():
            for pid in filter(str.isdigit, os.listdir("/proc")):
                try:
                    argv = _cmdline(pid)
                except OSError:
                    continue
                if b"node" in argv and b"slave" in argv and str(out).encode() in argv:
                    with contextlib.suppress(ProcessLookupError):
                        os.kill(int(pid), signal.SIGKILL)
                    return
            time.sleep(0.01)

    killer = threading.Thread(target=kill_the_slave, daemon=True)
    killer.start()
    try:
        code = main(["run", str(SCENARIO), "--realtime", "--out", str(out),
                     "--set", "scenario.duration_s=2", *(f"--set={s}" for s in SETTINGS)])
    finally:
        done.set()
    summary = json.loads((out / "summary.json").read_text())
    assert code == 3 and summary["exit_code"] == 3, summary["message"]
    assert "slave" in summary["message"]
    assert ("holds no messages" in summary["message"]
            or "no recording was made" in summary["message"]), summary["message"]
    assert summary["files"]["recording"] is None
    printed = capsys.readouterr().out.splitlines()
    (files,) = [line for line in printed if line.startswith("  files:")]
    assert "recording.mcap" not in files and "summary.json" in files


@pytest.mark.slow
def test_soak_writes_its_verdict(tmp_path, capsys):
    """``teleop soak`` (here 12 s): memory per process sampled, loop statistics and the
    recorder's lag per minute read back, every check named with PASS/FAIL, exit 0 or 1."""
    import json

    from teleop_app.cli import main

    code = main(["soak", "--minutes", "0.2", "--out", str(tmp_path / "soak")])
    verdict = json.loads((tmp_path / "soak" / "soak.json").read_text())
    assert code == (0 if verdict["passed"] else 1)
    assert verdict["exit_code"] == 0, verdict["message"]
    assert len(verdict["memory_mb"]) >= 5
    assert set(verdict["memory_mb"][0]) == {"t_s", "thumb", "index", "master", "slave",
                                            "recorder"}
    assert set(verdict["loops"]) == {"thumb", "index", "master", "slave"}
    assert verdict["thumb_samples_missing"] == 0
    # the recorder's own statistics came back from the recording's metadata
    assert verdict["recorder_refused"] == {}
    assert verdict["recorder_backlog"] and all(0.0 <= r["p99_s"] <= r["max_s"]
                                               for r in verdict["recorder_backlog"])
    out = capsys.readouterr().out
    assert all(("PASS " + name in out) or ("FAIL " + name in out) for name in verdict["checks"])
    assert main(["soak", "--minutes", "0"]) == 2
