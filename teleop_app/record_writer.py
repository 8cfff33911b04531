"""A recording written by a helper process, so the lockstep runner's core barely records.

:class:`OffloadedRecorder` has :class:`~teleop_app.recording.McapRecorder`'s API. Its
``write`` only appends ``(channel, t, msg)`` to a batch. Every ``batch`` messages the batch is
encoded in one orjson call (:func:`~contract.messages.encode_fields_of`, a JSON array of
the messages' fields: the one real cost left in the stepping process) and goes as one pickled
frame (4-byte length, then the pickle; a channel's first message brings its topic, type,
schema and head) down a pipe to ``python -m teleop_app.record_writer``. The writer cuts the
array into its objects, puts each behind its channel's head (byte for byte
:meth:`~contract.messages.Message.encode`) and makes the
:class:`~teleop_app.recording.McapFile` calls a ``McapRecorder`` makes, so the file is byte for
byte the same.

Encoding a message up to a batch after its publication relies on what the in-memory bus
relies on too (it hands the same objects to subscribers after the network delay): a
published message is never changed afterwards.

A NaN/inf (written as ``null``) stops the recording at that message; ``close()`` then raises
ValueError. The writer finishes the file at the end of its input: ``close()`` (which waits for
it) or the death of the stepping process, however it died (SIGKILL included), so a crashed
run leaves a finalised recording of everything up to its last sent batch. The writer has its
own session: Ctrl-C reaches only the stepping process, which then stops and closes cleanly.
"""

from __future__ import annotations

import fcntl
import logging
import os
import pickle
import struct
import subprocess
import sys
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any, BinaryIO

import orjson

from contract import messages
from contract.envelope import seq_and_stamp
from teleop_app.recording import McapFile, json_schema, stream_key

#: Messages per frame: ~23 simulated ms of a squeeze run (~45 kB), the most a SIGKILL loses.
BATCH = 128
#: Pipe capacity asked for (the Linux default maximum): the writer may lag ~0.5 s of a run.
PIPE_BYTES = 1 << 20
#: The writer's exit code after a message that held a NaN/inf.
EXIT_NON_FINITE = 65
_LENGTH = struct.Struct("<I")
_FIRST_OBJECT, _NEXT_OBJECT = b'[{"seq":', b'},{"seq":'
log = logging.getLogger(__name__)


class OffloadedRecorder:
    """Record to ``path`` through a writer process: ``write(key, msg, t)`` then ``close()``.

    Not thread-safe: one stepping thread writes (the lockstep runner).
    """

    def __init__(self, path: str | Path, metadata: Mapping[str, str] | None = None,
                 batch: int = BATCH) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with self.path.open("wb") as file:  # open errors surface here, not in the writer
            self._process = subprocess.Popen(
                [sys.executable, "-m", __name__, str(file.fileno())], stdin=subprocess.PIPE,
                pass_fds=(file.fileno(),), start_new_session=True)
        self._pipe: BinaryIO = self._process.stdin  # type: ignore[assignment]
        try:
            fcntl.fcntl(self._pipe.fileno(), fcntl.F_SETPIPE_SZ, PIPE_BYTES)
        except OSError:  # above /proc/sys/fs/pipe-max-size: keep the default 64 KiB
            pass
        self._batch_size = batch
        self._batch: list[tuple[int, float, messages.Message]] = []  # (channel, t, msg)
        self._new: list[tuple[Any, ...]] = []  # (index in batch, topic, type, schema, head)
        self._channel_of_key: dict[str, int] = {}
        self._closed = False
        self._sent = 0  # messages in the frames sent
        self._send(pickle.dumps({k: str(v) for k, v in (metadata or {}).items()}))

    @property
    def count(self) -> int:
        """Messages written so far."""
        return self._sent + len(self._batch)

    def write(self, key: str, msg: messages.Message, t: float) -> None:
        """Record ``msg`` published on ``key`` at run time ``t`` (s); encoded with its batch."""
        channel = self._channel_of_key.get(key)
        if channel is None:
            channel = self._new_channel(key, msg)
        batch = self._batch
        batch.append((channel, t, msg))
        if len(batch) >= self._batch_size:  # 0 once closed: _flush raises
            self._flush()

    def _new_channel(self, key: str, msg: messages.Message) -> int:
        channel = self._channel_of_key[key] = len(self._channel_of_key)
        self._new.append((len(self._batch), stream_key(key), msg.TYPE, json_schema(type(msg)),
                          msg.HEAD))
        return channel

    def _flush(self) -> None:
        batch = self._batch
        if self._closed:
            batch.clear()
            raise RuntimeError(f"recording {self.path} is closed")
        channels, times, msgs = zip(*batch, strict=True)
        self._send(pickle.dumps((self._new, channels, times, messages.encode_fields_of(msgs)),
                                pickle.HIGHEST_PROTOCOL))
        self._sent += len(batch)
        batch.clear()
        self._new = []

    def _send(self, frame: bytes) -> None:
        try:
            self._pipe.write(_LENGTH.pack(len(frame)) + frame)
            self._pipe.flush()
        except OSError as exc:
            raise RuntimeError(f"recording {self.path}: the writer process is gone "
                               f"(exit code {self._process.poll()})") from exc

    def close(self) -> None:
        """Send the last batch, let the writer finish the file and wait for it (idempotent).

        ValueError if a message held a NaN/inf (the file ends before it)."""
        if self._closed:
            return
        try:
            if self._batch:
                self._flush()
        finally:
            self._closed, self._batch_size = True, 0
            try:
                self._pipe.close()  # end of input: the writer finishes the file
            except OSError:
                pass  # the writer is gone: its exit code says why
            code = self._process.wait()
        if code == EXIT_NON_FINITE:
            raise ValueError(f"recording {self.path}: a message held a NaN/inf: the recording "
                             "ends before it (the writer's log names it)")
        if code != 0:
            raise RuntimeError(f"recording {self.path}: the writer process exited with {code}")

    def __enter__(self) -> OffloadedRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _frames(pipe: BinaryIO) -> Iterator[Any]:
    """The unpickled frames on ``pipe`` up to its end (a frame cut short is dropped)."""
    while len(head := pipe.read(_LENGTH.size)) == _LENGTH.size:
        (length,) = _LENGTH.unpack(head)
        frame = pipe.read(length)
        if len(frame) < length:
            return
        yield pickle.loads(frame)


def _objects(fields_json: bytes, n: int) -> list[tuple[bytes, int, float]]:
    """``(fields, seq, stamp)`` of each object of a batch's JSON array, ``fields`` being its
    text after ``{"seq":`` without the closing brace: the array is cut at ``},{"seq":`` (every
    message's first field; inside a string a ``"`` is escaped) or, should a nested object
    open with ``"seq"`` too, parsed."""
    pieces = fields_json[len(_FIRST_OBJECT):-2].split(_NEXT_OBJECT)
    try:
        if len(pieces) == n and fields_json.startswith(_FIRST_OBJECT):
            return [(piece, *seq_and_stamp(piece)) for piece in pieces]
    except ValueError:
        pass
    return [(orjson.dumps(v)[7:-1], v["seq"], v["stamp"]) for v in orjson.loads(fields_json)]


def write_frames(pipe: BinaryIO, file: BinaryIO) -> int:
    """The writer: metadata frame, then batches until the end of input; the exit code.

    Each object of a batch's JSON array goes behind its channel's head (byte for byte
    :meth:`~contract.messages.Message.encode`). At the first message holding a ``null`` (a
    NaN/inf) the recording stops: the rest of the input is read and dropped, and the exit
    code is :data:`EXIT_NON_FINITE`.
    """
    frames = _frames(pipe)
    recording = McapFile(file, next(frames, None))
    channels: list[tuple[int, bytes, str]] = []  # (MCAP channel id, message head, topic)
    try:
        for new_channels, batch_channels, times, fields_json in frames:
            check = b"null" in fields_json
            new = iter(new_channels)
            pending = next(new, None)
            batch = zip(batch_channels, times, _objects(fields_json, len(times)), strict=True)
            for i, (channel, t, (fields, seq, stamp)) in enumerate(batch):
                while pending is not None and pending[0] == i:  # its channel's first message
                    _, topic, type_name, schema, head = pending
                    channels.append((recording.channel(topic, type_name, schema), head, topic))
                    pending = next(new, None)
                channel_id, head, topic = channels[channel]
                data = b"".join((head, b'"seq":', fields, b"}"))
                if check:
                    try:
                        messages.refuse_null(data)
                    except ValueError:
                        log.error("%s: seq %s at t = %s s holds a NaN/inf: recording stopped",
                                  topic, seq, t)
                        for _ in frames:
                            pass
                        return EXIT_NON_FINITE
                recording.add(channel_id, t, stamp, seq, data)
            recording.flush()
    finally:
        recording.close()
    return 0


if __name__ == "__main__":
    logging.basicConfig(format="teleop record writer: %(message)s")
    with os.fdopen(int(sys.argv[1]), "wb") as out:
        sys.exit(write_frames(sys.stdin.buffer, out))
