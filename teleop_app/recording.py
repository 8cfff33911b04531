"""MCAP recordings: JSON-encoded messages with JSON schemas, one channel per stream.

A channel's topic is the stream key ``<node>/<stream>`` (``master/telemetry``); its schema is
the message class's :meth:`~contract.messages.Message.json_schema`. ``log_time`` is the
run time ``t`` (ns since the start of the run), ``publish_time`` the sender's stamp. The file is
written in small zstd chunks and flushed to the OS after every chunk, so a recorder that is
killed loses at most the open chunk; :func:`read_recording` reads a file that was never
finalised (no summary, truncated chunk) up to its last complete record.
"""

from __future__ import annotations

import functools
import importlib.metadata
import json
import logging
import platform
import struct
import threading
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any, BinaryIO

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from contract import messages
from contract.envelope import Envelope
from contract.errors import InputError

log = logging.getLogger(__name__)

#: Uncompressed bytes per chunk: about 0.1 s of a full 1 kHz run (2.4 MB/s), the most a
#: crash of the recorder itself can lose. The writer keeps one index entry per chunk until
#: the summary: 32 KiB chunks grew the recorder by 4.2 MB per minute of run, 256 KiB by 0.2.
CHUNK_SIZE = 256 * 1024
#: MCAP metadata record holding the run description (scenario, versions, session).
METADATA_NAME = "teleop"
#: MCAP metadata record the realtime recorder writes at the end (its own statistics)
RECORDER_STATS = "recorder"
PROFILE = ""  # no ROS profile: plain JSON messages
#: the recording's file name in a run's output directory
RECORDING = "recording.mcap"
#: the packages whose versions a recording and a run summary name
VERSIONED = ("teleop", "numpy", "scipy", "mujoco", "pin", "eclipse-zenoh", "mcap")


def stream_key(key: str) -> str:
    """``teleop/<session>/<node>/<stream>`` or ``<node>/<stream>`` -> ``<node>/<stream>``."""
    parts = key.split("/")
    if len(parts) < 2:
        raise ValueError(f"stream key {key!r} is not <node>/<stream>")
    return "/".join(parts[-2:])


def versions() -> dict[str, str]:
    """Python's and each :data:`VERSIONED` package's version (``not installed`` if absent)."""
    out = {"python": platform.python_version()}
    for name in VERSIONED:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def recording_metadata(scenario: Any, mode: str) -> dict[str, str]:
    """Run description stored in the MCAP metadata record (see docs/recording.md)."""
    return {
        "scenario_path": str(scenario.path),
        "scenario": json.dumps(scenario.as_dict(), default=str),
        "overrides": json.dumps(list(scenario.overrides)),
        "runner": mode,
        "versions": json.dumps(versions()),
    }


class McapFile:
    """The MCAP file itself: header and metadata, then channels and messages, then the summary.

    After :meth:`flush` every finished chunk is with the OS, so a killed process loses at most
    the open chunk. Not thread-safe (see :class:`McapRecorder`).
    """

    def __init__(self, file: BinaryIO, metadata: Mapping[str, str] | None = None) -> None:
        self._file = file
        self._writer = Writer(file, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
        self._writer.start(profile=PROFILE, library="teleop")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        if metadata:
            self._writer.add_metadata(METADATA_NAME, {k: str(v) for k, v in metadata.items()})
        file.flush()

    def channel(self, topic: str, type_name: str, schema: bytes) -> int:
        """The id of ``topic``'s channel, registered (with its schema) on first use."""
        channel = self._channels.get(topic)
        if channel is None:
            schema_id = self._schemas.get(type_name)
            if schema_id is None:
                schema_id = self._schemas[type_name] = self._writer.register_schema(
                    name=type_name, encoding="jsonschema", data=schema)
            channel = self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding="json", schema_id=schema_id)
        return channel

    def add(self, channel: int, t: float, stamp: float, seq: int, data: bytes) -> None:
        """One message: log time ``t`` and publish time ``stamp`` in s, ``seq`` mod 2**32."""
        self._writer.add_message(channel, max(0, round(t * 1e9)), data,
                                 max(0, round(stamp * 1e9)), seq & 0xFFFFFFFF)

    def metadata(self, name: str, data: Mapping[str, str]) -> None:
        """A metadata record ``name`` (indexed in the summary: found without a full read)."""
        self._writer.add_metadata(name, {k: str(v) for k, v in data.items()})

    def flush(self) -> None:
        """Hand what is written to the OS (cheap unless a chunk was just finished)."""
        self._file.flush()

    def close(self) -> None:
        """Write the summary and close the file."""
        try:
            self._writer.finish()
        finally:
            self._file.close()


@functools.cache
def json_schema(cls: type[messages.Message]) -> bytes:
    """The channel schema of a message class, as stored in the file."""
    return json.dumps(cls.json_schema()).encode()


class McapRecorder:
    """Write messages to an MCAP file: ``write(key, msg, t)`` then ``close()``.

    Thread-safe: a bus may call ``write`` from several callback threads.
    """

    def __init__(self, path: str | Path, metadata: Mapping[str, str] | None = None) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = McapFile(self.path.open("wb"), metadata)
        self._channel_of_key: dict[str, int] = {}  # bus key as given to write() -> channel id
        self._closed = False
        self._lock = threading.Lock()
        self.count = 0

    def write(self, key: str, msg: messages.Message, t: float) -> None:
        """Record ``msg`` published on ``key`` at run time ``t`` (s)."""
        self.add(key, type(msg), Envelope(msg.seq, msg.stamp), msg.encode(), t)

    def add(self, key: str, cls: type[messages.Message], envelope: Envelope, data: bytes,
            t: float, flush: bool = True) -> None:
        """Record ``data``, a payload of ``cls`` with ``envelope`` (contract.envelope), as it
        came on ``key`` at run time ``t`` (s); ``flush`` False leaves handing the file to the
        OS to the caller's :meth:`flush`."""
        with self._lock:
            self._check_open()
            channel = self._channel_of_key.get(key)
            if channel is None:
                channel = self._channel_of_key[key] = self._file.channel(
                    stream_key(key), cls.TYPE, json_schema(cls))
            self._file.add(channel, t, envelope.stamp, envelope.seq, data)
            if flush:
                self._file.flush()
            self.count += 1

    def metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Add a metadata record ``name`` (e.g. the recorder's own statistics at the end)."""
        with self._lock:
            self._check_open()
            self._file.metadata(name, data)

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError(f"recording {self.path} is closed")

    def flush(self) -> None:
        """Hand what is written to the OS (a killed process then loses at most the open
        chunk)."""
        with self._lock:
            if not self._closed:
                self._file.flush()

    def close(self) -> None:
        """Write the summary and close the file (idempotent)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._file.close()

    def __enter__(self) -> McapRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _records(path: Path) -> Iterator[Any]:
    """MCAP records in file order, stopping quietly at a truncated end."""
    try:
        fh = path.open("rb")
    except OSError as exc:
        raise InputError(f"{path}: cannot read recording: {exc.strerror or exc}") from None
    with fh:
        reader = StreamReader(fh, record_size_limit=1 << 30)
        first = True
        try:
            for record in reader.records:
                if first and not isinstance(record, Header):
                    raise InputError(f"{path}: not an MCAP recording (no header)")
                first = False
                yield record
        except (McapError, EOFError, struct.error, ValueError) as exc:
            if first:
                raise InputError(f"{path}: not an MCAP recording ({exc or type(exc).__name__})"
                                 ) from None
            log.warning("%s: recording ends early (%s): read up to the last full record",
                        path, type(exc).__name__)


def read_recording(path: str | Path) -> Iterator[tuple[str, messages.Message, float]]:
    """Yield ``(key, msg, t)`` in file order; undecodable messages are skipped and logged."""
    path = Path(path)
    channels: dict[int, str] = {}
    for record in _records(path):
        if isinstance(record, Channel):
            channels[record.id] = record.topic
        elif isinstance(record, Message) and record.channel_id in channels:
            try:
                msg = messages.decode(record.data)
            except messages.DecodeError as exc:
                log.warning("%s: dropped a message on %s: %s", path,
                            channels[record.channel_id], exc)
                continue
            yield channels[record.channel_id], msg, record.log_time / 1e9


def read_metadata(path: str | Path) -> dict[str, str]:
    """The run description stored in the recording (empty when there is none)."""
    for record in _records(Path(path)):
        if isinstance(record, Metadata) and record.name == METADATA_NAME:
            return dict(record.metadata)
        if isinstance(record, Message | Schema):
            break
    return {}


def read_recorder_stats(path: str | Path) -> dict[str, Any]:
    """The realtime recorder's own statistics, written at the end of the recording: messages
    stored, refused ones (``"<stream>: <reason>"`` -> count) and the per-minute backlog
    (teleop_app.record_tap); empty for a lockstep recording or one cut short."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            found = [m for m in make_reader(fh).iter_metadata() if m.name == RECORDER_STATS]
    except (OSError, McapError, EOFError, struct.error, ValueError):
        return {}
    if not found:
        return {}
    data = found[-1].metadata
    return {"messages": int(data["messages"]), "refused": json.loads(data["refused"]),
            "backlog": json.loads(data["backlog"])}


def check_recording(path: str | Path) -> Path:
    """``path`` if it is a readable MCAP recording with at least one message, else InputError."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such recording")
    for _ in read_recording(path):
        return path
    raise InputError(f"{path}: recording holds no messages")
