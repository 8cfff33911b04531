"""A payload's envelope, read without decoding it: what a recorder needs to store the bytes.

:meth:`~contract.messages.Message.encode` writes ``HEAD`` (type and schema version), then
``"seq":<int>,"stamp":<float>`` and the other fields. A recorder stores the payload as it
came, under the stream's channel, with its ``seq`` and ``stamp`` as MCAP's sequence and
publish time; it need not build the message (:func:`~contract.messages.decode` costs 8–49 µs
per message here, :func:`envelope_of` about 1.5 µs). What it checks: the size limit, the
stream's type in the head, the encoder's field order, a non-negative ``seq``, a finite
``stamp`` and no ``null`` (a NaN/inf). The fields themselves are checked where the recording
is read (:func:`teleop_app.recording.read_recording` decodes every message and skips, with a
warning, any that do not decode).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from contract.errors import DecodeError
from contract.messages import MAX_PAYLOAD, Message, refuse_null

SEQ = b'"seq":'
_STAMP = b'"stamp":'


class Envelope(NamedTuple):
    """The per-stream sequence number and the sender's time (s) of one payload."""

    seq: int
    stamp: float


def seq_and_stamp(text: bytes, start: int = 0) -> Envelope:
    """``<seq>,"stamp":<stamp>`` at ``text[start:]``, then ``,`` or the end (or ``}``);
    ValueError for anything else."""
    comma = text.index(b",", start)
    if not text.startswith(_STAMP, comma + 1):
        raise ValueError("seq is not followed by stamp")
    begin = comma + 1 + len(_STAMP)
    end = text.find(b",", begin)
    if end < 0:
        end = len(text) - text.endswith(b"}")
    return Envelope(int(text[start:comma]), float(text[begin:end]))


def envelope_of(payload: bytes, cls: type[Message]) -> Envelope:
    """The envelope of ``payload`` if it is ``cls``'s encoding (see the module); otherwise a
    DecodeError whose text is the reason, the same for every payload so refused (a recorder
    counts by it)."""
    if len(payload) > MAX_PAYLOAD:
        raise DecodeError(f"over {MAX_PAYLOAD} bytes")
    if not (payload.startswith(cls.HEAD) and payload.startswith(SEQ, len(cls.HEAD))
            and payload.endswith(b"}")):
        raise DecodeError(f"not a payload of type {cls.TYPE}")
    try:
        envelope = seq_and_stamp(payload, len(cls.HEAD) + len(SEQ))
    except ValueError:
        raise DecodeError("no readable seq and stamp") from None
    if envelope.seq < 0 or not math.isfinite(envelope.stamp):
        raise DecodeError("a negative seq or a non-finite stamp")
    try:
        refuse_null(payload)
    except ValueError:  # orjson's JSONDecodeError is one too: a null in a payload not JSON
        raise DecodeError("a null (NaN/inf) or not JSON") from None
    return envelope
