"""Every process role and stream of a run, named once.

A stream key is ``<role>/<stream>`` (``master/object_cmd``); on Zenoh it lives under
``teleop/<session>/<role>/<stream>``. The rest of the product takes keys, roles and what
is impaired from here instead of spelling them.
"""

from __future__ import annotations

from typing import NamedTuple

from contract.messages import (
    DeviceState,
    ForceCommand,
    LoopStats,
    MasterTelemetry,
    Message,
    ObjectCommand,
    ObjectFeedback,
    SlaveTelemetry,
)

#: the two master devices, one per finger, in the order the master station reads them
DEVICES: tuple[str, ...] = ("thumb", "index")
MASTER = "master"
SLAVE = "slave"
RECORDER = "recorder"
#: why a receiver refuses a payload before decoding its fields (besides DecodeError.reason)
NOT_A_STREAM = "not a stream of the run"
WRONG_TYPE = "not the stream's type"
#: the roles whose node a runner steps (a realtime run adds the recorder process)
STEPPING_ROLES: tuple[str, ...] = (*DEVICES, MASTER, SLAVE)
#: every process of a realtime run
ROLES: tuple[str, ...] = (*STEPPING_ROLES, RECORDER)


class Stream(NamedTuple):
    """One stream: key, message type, the rate it is published at, and whether the network
    model of delay, jitter and loss impairs it (``impaired``: it crosses the master–slave
    channel). Every stream is recorded."""

    key: str
    type: type[Message]
    rate: str  # "device", "master", "slave" (the configured rate of that part) or "1 Hz"
    impaired: bool = False

    @property
    def role(self) -> str:
        return self.key.split("/", 1)[0]

    @property
    def name(self) -> str:
        return self.key.split("/", 1)[1]


def key(role: str, stream: str) -> str:
    """The stream key ``<role>/<stream>``."""
    return f"{role}/{stream}"


def state_key(device: str) -> str:
    """The device's state stream (``thumb/state``)."""
    return key(device, "state")


def force_key(device: str) -> str:
    """The master station's force command to one device (``master/force_thumb``)."""
    return key(MASTER, f"force_{device}")


def stats_key(role: str) -> str:
    """A process's loop statistics (``slave/loop_stats``), published once a second."""
    return key(role, "loop_stats")


THUMB_STATE, INDEX_STATE = (state_key(d) for d in DEVICES)
FORCE_THUMB, FORCE_INDEX = (force_key(d) for d in DEVICES)
OBJECT_CMD = key(MASTER, "object_cmd")
OBJECT_FEEDBACK = key(SLAVE, "object_feedback")
MASTER_TELEMETRY = key(MASTER, "telemetry")
SLAVE_TELEMETRY = key(SLAVE, "telemetry")

STREAMS: tuple[Stream, ...] = (
    *(Stream(state_key(d), DeviceState, "device") for d in DEVICES),
    *(Stream(force_key(d), ForceCommand, "master") for d in DEVICES),
    Stream(OBJECT_CMD, ObjectCommand, "slave", impaired=True),
    Stream(OBJECT_FEEDBACK, ObjectFeedback, "slave", impaired=True),
    Stream(MASTER_TELEMETRY, MasterTelemetry, "master"),
    Stream(SLAVE_TELEMETRY, SlaveTelemetry, "slave"),
    *(Stream(stats_key(r), LoopStats, "1 Hz") for r in STEPPING_ROLES),
)
BY_KEY: dict[str, Stream] = {s.key: s for s in STREAMS}
#: the streams that cross the master–slave channel, through the network model
IMPAIRED: tuple[str, ...] = tuple(s.key for s in STREAMS if s.impaired)
#: output stream -> the input whose origin it carries: thumb sample -> … -> thumb force
#: (the realtime runtime measures the end-to-end latency along this chain)
TRACE: dict[str, str] = {
    OBJECT_CMD: THUMB_STATE,
    OBJECT_FEEDBACK: OBJECT_CMD,
    FORCE_THUMB: OBJECT_FEEDBACK,
}
#: (device, its force stream): where the end-to-end latency is measured
TRACE_END: tuple[str, str] = (DEVICES[0], FORCE_THUMB)
