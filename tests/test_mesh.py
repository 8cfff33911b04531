"""The run's full mesh (teleop_app.bus.mesh): known Zenoh ids, configured links between the
local processes, and the wait for every link before a process shows itself."""

import logging
import re
import time

from contract.streams import ROLES
from teleop_app import node_process
from teleop_app.bus.mesh import MESH, local_endpoints, peers_of, run_zid
from teleop_app.bus.zenoh_bus import ZenohBus, ZenohConfig
from teleop_app.launcher import START_ORDER, free_loopback_port


def test_run_zids_are_valid_distinct_and_the_same_on_every_host():
    zids = {run_zid("run1", role) for role in MESH}
    assert len(zids) == len(MESH)
    assert all(re.fullmatch(r"[1-9a-f][0-9a-f]{31}", z) for z in zids)
    assert run_zid("run1", "slave") == run_zid("run1", "slave") != run_zid("run2", "slave")
    peers = peers_of("run1", "slave")
    assert sorted(peers.values()) == sorted(set(MESH) - {"slave"})
    assert run_zid("run1", "slave") not in peers


def test_each_local_process_dials_the_hub_and_every_one_started_before_it():
    ports = {role: 7000 + i for i, role in enumerate(START_ORDER)}
    ends = local_endpoints("tcp/0.0.0.0:7447", START_ORDER, ports)
    first, *rest = START_ORDER
    assert ends[first].connect == ("tcp/0.0.0.0:7447",)
    for i, role in enumerate(START_ORDER):
        assert ends[role].listen == f"tcp/0.0.0.0:{ports[role]}"
        assert ends[role].reach == f"tcp/127.0.0.1:{ports[role]}"  # a wildcard, from here
        assert ends[role].connect[1:] == tuple(ends[r].reach for r in START_ORDER[:i])
    # every pair of local processes has exactly one configured link
    dials = {frozenset((a, b)) for a in START_ORDER for b in START_ORDER
             if ends[b].reach in ends[a].connect}
    assert len(dials) == len(START_ORDER) * (len(START_ORDER) - 1) // 2


def test_the_configured_links_make_the_whole_mesh_without_gossip_whatever_the_start_order():
    """Real Zenoh sessions with gossip off: only the configured links exist. The last roles
    open first, so their dials to the earlier ones fail until those listen (Zenoh retries a
    configured endpoint); every process ends up linked to every other."""
    session, hub = "meshtest", f"tcp/127.0.0.1:{free_loopback_port()}"
    ends = local_endpoints(hub, ROLES, {r: free_loopback_port() for r in ROLES})
    buses = {"launcher": ZenohBus(session, ZenohConfig(listen=(hub,), gossip=False,
                                                       zid=run_zid(session, "launcher")))}
    try:
        for role in reversed(ROLES):
            buses[role] = ZenohBus(session, ZenohConfig(
                listen=(ends[role].listen,), connect=ends[role].connect, gossip=False,
                zid=run_zid(session, role)))
        t0 = time.monotonic()
        for role, bus in buses.items():
            assert bus.wait_for_peers(peers_of(session, role), 15.0, lambda: False) == set(), role
        assert time.monotonic() - t0 < 15.0
    finally:
        for bus in buses.values():
            bus.close()


def test_a_process_missing_a_link_does_not_show_itself_and_names_who_is_missing(
        monkeypatch, caplog):
    session, hub = "meshtest2", f"tcp/127.0.0.1:{free_loopback_port()}"
    launcher = ZenohBus(session, ZenohConfig(listen=(hub,), zid=run_zid(session, "launcher")))
    thumb = ZenohBus(session, ZenohConfig(connect=(hub,), zid=run_zid(session, "thumb")))
    monkeypatch.setattr(node_process, "START_TIMEOUT_S", 1.0)
    try:
        with caplog.at_level(logging.ERROR):
            assert not node_process._linked_to_the_run(thumb, session, "thumb",
                                                       node_process.StopFlag())
        assert "thumb: no Zenoh link to index, master, recorder, slave within 1 s" in caplog.text
        assert thumb.wait_for_peers({run_zid(session, "launcher")}, 5.0, lambda: False) == set()
    finally:
        thumb.close()
        launcher.close()
