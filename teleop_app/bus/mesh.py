"""The run's full mesh: every process linked to every other before the clock starts.

Zenoh peers in ``peer_to_peer`` routing forward nothing for one another: a message reaches a
subscriber only over a direct link. Peers that only know the hub find each other through
gossip, and on this machine about one realtime run in twelve started with one pair never
linked (the slave and the recorder: the recording held no slave stream). So a run does not
leave the mesh to chance:

- every process of a run has a known Zenoh id, :func:`run_zid` of the session and its role;
- the launcher gives each local process its own listen endpoint and has it connect to the
  hub and to the processes started before it (:func:`local_endpoints`); Zenoh retries a
  configured endpoint until it answers, so each pair gets its link however slowly a process
  starts (gossip still links a process started by hand on another host);
- a process shows its liveliness token only once it holds a link to every other process of
  the run (:meth:`~teleop_app.bus.zenoh_bus.ZenohBus.wait_for_peers` on :func:`peers_of`),
  and the launcher starts the clock only when every token is there.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable, Mapping
from typing import NamedTuple

from contract.streams import ROLES

LAUNCHER = "launcher"
#: the processes a run needs linked to one another (the dashboard is optional and not waited for)
MESH: tuple[str, ...] = (*ROLES, LAUNCHER)


def run_zid(session: str, role: str) -> str:
    """The Zenoh id of ``role``'s process in ``session``: 32 lowercase hex digits (128 bits,
    no leading zero, as Zenoh asks), the same on every host."""
    digest = hashlib.blake2b(f"{session}/{role}".encode(), digest_size=16).hexdigest()
    return "1" + digest[1:]


def peers_of(session: str, role: str) -> dict[str, str]:
    """``{zid: role}`` of the processes ``role`` must be linked to before it shows itself."""
    return {run_zid(session, r): r for r in MESH if r != role}


class Endpoints(NamedTuple):
    """Where one local process listens, how the others on its host reach it, whom it dials."""

    listen: str
    reach: str
    connect: tuple[str, ...]


def local_endpoints(hub: str, roles: Iterable[str], ports: Mapping[str, int]
                    ) -> dict[str, Endpoints]:
    """The endpoints of the processes started on the hub's host, in start order: each
    listens on ``ports[role]`` on the hub's interface and connects to the hub and to every
    process before it (so every local pair has one configured link).

    ``hub`` is ``tcp/HOST:PORT``; a wildcard host (``0.0.0.0``, ``[::]``) is reached as
    ``127.0.0.1`` from this host.
    """
    proto, _, address = hub.partition("/")
    host = address.rpartition(":")[0]
    local_host = "127.0.0.1" if host in ("0.0.0.0", "[::]") else host
    out: dict[str, Endpoints] = {}
    for role in roles:
        port = ports[role]
        out[role] = Endpoints(f"{proto}/{host}:{port}", f"{proto}/{local_host}:{port}",
                              (hub, *(e.reach for e in out.values())))
    return out
