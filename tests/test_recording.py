"""Recording contract: MCAP with JSON messages and schemas, readable after a crash."""

from __future__ import annotations

import dataclasses
import json
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from contract import messages
from contract.errors import InputError
from contract.messages import DeviceState, MasterTelemetry, SlaveTelemetry, decode
from contract.streams import NOT_A_STREAM
from teleop_app.record_tap import Backlog, RecordTap
from teleop_app.record_writer import OffloadedRecorder
from teleop_app.recording import (
    RECORDER_STATS,
    McapRecorder,
    read_metadata,
    read_recorder_stats,
    read_recording,
    stream_key,
)

ROOT = Path(__file__).resolve().parents[1]


def sample_messages(n: int):
    for i in range(n):
        t = i * 1e-3
        yield "teleop/s1/thumb/state", DeviceState(seq=i + 1, stamp=t, p_Nm=[0.0, -0.03, t]), t
        if i % 5 == 0:
            yield "slave/telemetry", SlaveTelemetry(
                seq=i // 5 + 1, stamp=t, internal_force=1.0 + t,
                contact_force_true={"thumb": [1.0, 0.0, t]}, phase="teleop"), t


def test_round_trip_keeps_every_message_key_and_time(tmp_path):
    path = tmp_path / "r.mcap"
    written = list(sample_messages(500))
    with McapRecorder(path, {"scenario": "x"}) as rec:
        for key, msg, t in written:
            rec.write(key, msg, t)
    read = list(read_recording(path))
    assert [(k, m) for k, m, _ in read] == [(stream_key(k), m) for k, m, _ in written]
    assert [t for *_, t in read] == pytest.approx([t for *_, t in written], abs=1e-9)  # ns
    assert read_metadata(path) == {"scenario": "x"}


def test_standard_reader_sees_json_channels_with_schemas(tmp_path):
    path = tmp_path / "r.mcap"
    with McapRecorder(path) as rec:
        for key, msg, t in sample_messages(50):
            rec.write(key, msg, t)
    with path.open("rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        topics = {c.topic: c for c in summary.channels.values()}
        assert set(topics) == {"thumb/state", "slave/telemetry"}
        for channel in topics.values():
            assert channel.message_encoding == "json"
            schema = summary.schemas[channel.schema_id]
            assert schema.encoding == "jsonschema"
            assert json.loads(schema.data)["type"] == "object"
        n = 0
        for _schema, _channel, message in reader.iter_messages():
            decoded = decode(message.data)
            assert decoded.seq == message.sequence
            assert message.log_time == round(decoded.stamp * 1e9)
            n += 1
        assert n == summary.statistics.message_count == 60


WRITER = textwrap.dedent("""
    import os, signal, sys
    from contract.messages import MasterTelemetry
    from teleop_app.recording import McapRecorder
    rec = McapRecorder(sys.argv[1], {"run": "crash"})
    for i in range(100000):
        msg = MasterTelemetry(seq=i + 1, stamp=i * 1e-3, d_m=0.06)
        rec.write("master/telemetry", msg, i * 1e-3)
        if i == int(sys.argv[2]):
            print("ready", flush=True)
            signal.pause()
""")


@pytest.mark.parametrize("n_before_kill", [3, 20000])
def test_a_killed_writer_leaves_a_readable_recording(tmp_path, n_before_kill):
    path = tmp_path / "crash.mcap"
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(path), str(n_before_kill)],
                            stdout=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        assert proc.stdout.readline().strip() == "ready"
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    read = list(read_recording(path))
    # everything but at most the chunk open at the kill is there, in order, intact
    seqs = [m.seq for _, m, _ in read]
    assert seqs == list(range(1, len(seqs) + 1))
    if n_before_kill > 10000:
        assert len(seqs) > n_before_kill - 1000
    assert all(isinstance(m, MasterTelemetry) and m.d_m == 0.06 for _, m, _ in read)
    assert read_metadata(path) == {"run": "crash"}


def test_a_truncated_file_reads_up_to_the_last_full_record(tmp_path):
    path = tmp_path / "r.mcap"
    with McapRecorder(path) as rec:
        for key, msg, t in sample_messages(3000):
            rec.write(key, msg, t)
    full = list(read_recording(path))
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    part = list(read_recording(cut))
    assert 0 < len(part) < len(full)
    assert part == full[: len(part)]


def test_missing_or_corrupt_recordings_are_input_errors(tmp_path):
    with pytest.raises(InputError, match="cannot read"):
        list(read_recording(tmp_path / "none.mcap"))
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"this is not an mcap file at all")
    with pytest.raises(InputError, match="not an MCAP recording"):
        list(read_recording(bad))


def test_closed_recorder_refuses_writes_and_nan(tmp_path):
    rec = McapRecorder(tmp_path / "r.mcap")
    with pytest.raises(ValueError):
        rec.write("master/telemetry", MasterTelemetry(d_m=float("nan")), 0.0)
    rec.close()
    rec.close()
    with pytest.raises(RuntimeError, match="closed"):
        rec.write("master/telemetry", MasterTelemetry(), 0.0)


def test_stream_keys():
    assert stream_key("teleop/abc/slave/telemetry") == "slave/telemetry"
    assert stream_key("slave/telemetry") == "slave/telemetry"
    with pytest.raises(ValueError):
        stream_key("telemetry")


def test_concurrent_writers_lose_nothing(tmp_path):
    import threading

    path = tmp_path / "r.mcap"
    rec = McapRecorder(path)

    def writer(node: str) -> None:
        for i in range(2000):
            rec.write(f"{node}/state", DeviceState(seq=i + 1, stamp=i * 1e-3), i * 1e-3)

    threads = [threading.Thread(target=writer, args=(n,)) for n in ("a", "b", "c", "d")]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    rec.close()
    by_key: dict[str, list[int]] = {}
    for key, msg, _ in read_recording(path):
        by_key.setdefault(key, []).append(msg.seq)
    assert by_key == {f"{n}/state": list(range(1, 2001)) for n in ("a", "b", "c", "d")}


# --- the lockstep runner's recorder: a writer process fed batches over a pipe ---------------


def odd_messages():
    """Every message type, with values whose JSON must survive the writer's parse and re-write."""
    from contract.messages import message_types

    floats = [-0.0, 1e-7, 5e-324, 1.7976931348623157e308, 0.1 + 0.2, -123456.789, 3.0]
    for i, cls in enumerate(message_types().values()):
        msg = cls(seq=2**33 + i, stamp=0.1 * i)
        for f in dataclasses.fields(cls)[2:]:
            value = {float: floats[i % len(floats)], int: -7, bool: True,
                     str: 'é "q" \\ \n ☃'}.get(type(getattr(msg, f.name)))
            if isinstance(getattr(msg, f.name), list):
                value = floats
            elif isinstance(getattr(msg, f.name), dict):
                value = {"thumb": floats[:3], "ü": -1e-300}
            setattr(msg, f.name, value)
        yield f"odd/{cls.TYPE}", msg, 0.1 * i
    # objects inside a list that open like a message: the writer cannot cut the batch there
    nested = [{"seq": 1, "stamp": 2.0}, {"seq": 2}]
    yield "odd/nested", MasterTelemetry(seq=1, p_Nm_thumb=nested), 1.0
    yield "odd/base", messages.Message(seq=5, stamp=1e-3), 1.0  # no field after the stamp


def test_offloaded_recording_is_byte_for_byte_a_direct_one(tmp_path):
    written = [*sample_messages(3000), *odd_messages()]
    with McapRecorder(tmp_path / "direct.mcap", {"scenario": "x"}) as rec:
        for key, msg, t in written:
            rec.write(key, msg, t)
    with OffloadedRecorder(tmp_path / "offloaded.mcap", {"scenario": "x"}, batch=50) as rec:
        for key, msg, t in written:
            rec.write(key, msg, t)
        assert rec.count == len(written)
    assert rec.count == len(written)
    direct = (tmp_path / "direct.mcap").read_bytes()
    assert (tmp_path / "offloaded.mcap").read_bytes() == direct
    with (tmp_path / "offloaded.mcap").open("rb") as fh:  # finalised: summary and statistics
        assert make_reader(fh).get_summary().statistics.message_count == len(written)


def test_offloaded_recorder_refuses_nan_and_writes_after_close(tmp_path):
    path = tmp_path / "r.mcap"
    rec = OffloadedRecorder(path, batch=10)
    for i in range(1, 30):
        rec.write("master/telemetry", MasterTelemetry(seq=i, d_m=float("nan") if i == 14 else 0.06),
                  i * 1e-3)
    with pytest.raises(ValueError, match="NaN/inf"):
        rec.close()
    rec.close()
    with pytest.raises(RuntimeError, match="closed"):
        rec.write("master/telemetry", MasterTelemetry(), 0.0)
    assert [m.seq for _, m, _ in read_recording(path)] == list(range(1, 14))  # up to the NaN


OFFLOADED_WRITER = textwrap.dedent("""
    import os, signal, sys
    from contract.messages import MasterTelemetry
    from teleop_app.record_writer import OffloadedRecorder
    rec = OffloadedRecorder(sys.argv[1], {"run": "crash"}, batch=100)
    for i in range(int(sys.argv[2])):
        rec.write("master/telemetry", MasterTelemetry(seq=i + 1, stamp=i * 1e-3), i * 1e-3)
    print(rec._process.pid, flush=True)
    signal.pause()
""")


def _wait_gone(pid: int, timeout_s: float = 30.0) -> None:
    """Until ``pid`` is gone or a zombie (it is not our child: nobody here reaps it)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except (FileNotFoundError, ProcessLookupError):
            return
        if state in "ZX":
            return
        time.sleep(0.02)
    raise AssertionError(f"writer {pid} still running {timeout_s} s after its parent died")


def test_sigkilling_the_stepping_process_leaves_a_finalised_recording(tmp_path):
    path = tmp_path / "crash.mcap"
    proc = subprocess.Popen([sys.executable, "-c", OFFLOADED_WRITER, str(path), "1250"],
                            stdout=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        writer_pid = int(proc.stdout.readline())
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    _wait_gone(writer_pid)  # end of its input: it finishes the file
    seqs = [m.seq for _, m, _ in read_recording(path)]
    assert seqs == list(range(1, 1201))  # every sent batch of 100, not the 50 left unsent
    with path.open("rb") as fh:
        assert make_reader(fh).get_summary().statistics.message_count == 1200
    assert read_metadata(path) == {"run": "crash"}


class _Failing:
    """A 1 kHz node that raises at ``t = 0.3`` s."""

    name, rate_hz, subscriptions = "thumb", 1000.0, ()

    def step(self, t, inputs):
        if t >= 0.3:
            raise RuntimeError("node failed")
        return {"state": DeviceState(p_Nm=[t, 0.0, 0.0])}


def test_a_lockstep_run_that_raises_leaves_a_finalised_recording(tmp_path, monkeypatch):
    from teleop_app import system
    from teleop_app.run import RECORDING, run_lockstep_scenario
    from teleop_app.scenario import load_scenario

    monkeypatch.setattr(system, "build_nodes", lambda scenario: [_Failing()])
    scenario = load_scenario(ROOT / "scenarios" / "hold.toml")
    with pytest.raises(RuntimeError, match="node failed"):
        run_lockstep_scenario(scenario, tmp_path)
    path = tmp_path / RECORDING
    read = list(read_recording(path))
    assert [m.seq for _, m, _ in read] == list(range(1, 301))  # t = 0 .. 0.299
    assert read_metadata(path)["runner"] == "lockstep"
    with path.open("rb") as fh:
        assert make_reader(fh).get_summary().statistics.message_count == 300


def test_encode_is_the_json_of_the_fields_behind_the_head():
    import orjson

    from contract.messages import encode_fields_of, message_types, refuse_null

    for cls in message_types().values():
        msg = cls(seq=3, stamp=0.25)
        assert msg.encode() == orjson.dumps(msg.to_dict(), option=orjson.OPT_NON_STR_KEYS)
        assert msg.encode() == msg.HEAD + msg.encode_fields()[1:]
        assert decode(msg.encode()) == msg
    batch = [DeviceState(seq=1, status="null"), MasterTelemetry(seq=2, d_m=float("inf"))]
    assert orjson.loads(encode_fields_of(batch)) == [orjson.loads(m.encode_fields()) for m in batch]
    refuse_null(batch[0].encode())  # "null" in a string is a string
    with pytest.raises(ValueError, match="Out of range"):
        refuse_null(batch[1].encode_fields())


def test_the_realtime_tap_stores_payloads_as_they_came_and_counts_what_it_refuses(tmp_path):
    """The recorder's tap (teleop_app.record_tap): a run's payload is stored byte for byte
    under its stream with its own seq, stamp and receipt time; a payload of another type, an
    unknown key and a NaN are refused and counted by stream and reason; the file stays
    readable."""
    path = tmp_path / "r.mcap"
    good = DeviceState(seq=3, stamp=0.25, p_Nm=[0.01, -0.03, 0.0]).encode()
    with McapRecorder(path) as rec:
        t0 = time.perf_counter() - 0.5  # the run started 0.5 s ago
        tap = RecordTap(rec, lambda t_receipt: t_receipt - t0)  # receipt -> run time
        tap("thumb/state", good, t0 + 0.5)
        tap("master/object_cmd", good, t0 + 0.5)  # a DeviceState on the object-command stream
        tap("made/up", good, t0 + 0.5)
        tap("index/state", good.replace(b'"stamp":0.25', b'"stamp":NaN'), t0 + 0.5)
        tap("index/state", good.replace(b"0.01", b"null"), t0 + 0.5)
        rec.metadata(RECORDER_STATS, tap.metadata())
    assert tap.refused == {("master/object_cmd", "not a payload of type object_cmd"): 1,
                           ("made/up", NOT_A_STREAM): 1,
                           ("index/state", "a negative seq or a non-finite stamp"): 1,
                           ("index/state", "a null (NaN/inf) or not JSON"): 1}
    with path.open("rb") as fh:
        (_, channel, record), = make_reader(fh).iter_messages()
    assert (channel.topic, record.data, record.sequence) == ("thumb/state", good, 3)
    assert record.publish_time == 250_000_000
    assert record.log_time == pytest.approx(500_000_000, abs=1)
    assert [(k, m.seq) for k, m, _ in read_recording(path)] == [("thumb/state", 3)]
    stats = read_recorder_stats(path)  # the recorder's own statistics, from the summary
    assert stats["messages"] == 1 and sum(stats["refused"].values()) == 4
    assert stats["refused"]["made/up: " + NOT_A_STREAM] == 1
    (minute,) = stats["backlog"]
    assert minute["minute"] == 0 and 0.0 <= minute["median_s"] <= minute["max_s"] < 1.0
    assert read_recorder_stats(tmp_path / "missing.mcap") == {}


def test_the_backlog_is_summarised_per_minute_of_receipt():
    backlog = Backlog()
    for i in range(200):  # two minutes and a bit: waits 1 ms, then 2 ms, then 3 ms
        backlog.add(i * 0.65, 1e-3 * (1 + int(i * 0.65 // 60)))
    rows = backlog.summary()
    assert [r["minute"] for r in rows] == [0, 1, 2]
    assert [r["median_s"] for r in rows] == pytest.approx([1e-3, 2e-3, 3e-3], rel=0.05)
    assert all(r["median_s"] <= r["p99_s"] <= r["max_s"] for r in rows)
