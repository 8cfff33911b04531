"""The run's Zenoh link admits only the run's own processes, each publishing only its keys.

- credentials: a fresh 0600 file in a 0700 directory, one random password per user, never on
  a command line; a file others may read, or without the user's line, is an input error;
- authentication and access control on real Zenoh sessions: a client without credentials
  cannot open a session, a peer without them connected to the hub sees nothing and delivers
  nothing, and an authenticated user cannot publish under another's keys;
- an intruder against a realtime run (it knows the hub's endpoint and the session name, as
  anyone reading ``ps`` does): it sees none of the run's keys, its forged 12 N force commands
  and object commands reach nobody, and the run ends 0 with the forces it would have had.
"""

from __future__ import annotations

import os
import stat
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

from contract.errors import InputError
from contract.messages import ForceCommand, ObjectCommand
from teleop_app.bus.credentials import USERS, issue, load
from teleop_app.bus.zenoh_bus import ZenohBus, ZenohConfig
from teleop_app.launcher import free_loopback_port, node_command, run_realtime
from teleop_app.recording import read_recording

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "hold.toml"


def test_credentials_are_private_and_fresh(tmp_path):
    path = issue(tmp_path / "run")
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert stat.S_IMODE(path.parent.stat().st_mode) == 0o700
    lines = dict(line.split(":", 1) for line in path.read_text().splitlines())
    assert set(lines) == set(USERS)
    assert len(set(lines.values())) == len(USERS)  # one password per user
    assert all(len(p) >= 32 for p in lines.values())
    other = dict(line.split(":", 1) for line in issue(tmp_path / "other").read_text().splitlines())
    assert not set(other.values()) & set(lines.values())  # fresh per run
    master = load(path, "master")
    assert master.password == lines["master"]
    # a node gets the file's path, never a password
    argv = node_command("master", SCENARIO, [], "s", tmp_path, ["tcp/127.0.0.1:1"], path)
    assert str(path) in argv and not any(p in " ".join(argv) for p in lines.values())


def test_bad_credentials_are_input_errors(tmp_path):
    path = issue(tmp_path / "run")
    with pytest.raises(InputError, match="no credentials for 'intruder'"):
        load(path, "intruder")
    os.chmod(path, 0o644)
    with pytest.raises(InputError, match=r"readable by others \(mode 644\)"):
        load(path, "master")
    with pytest.raises(InputError, match="No such file"):
        load(tmp_path / "missing", "master")


def _wait(predicate, timeout_s: float = 3.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return predicate()


def test_only_the_runs_users_join_and_each_publishes_only_its_keys(tmp_path):
    session = "sec"
    hub, slave_ep = (f"tcp/127.0.0.1:{free_loopback_port()}" for _ in range(2))
    path = issue(tmp_path / "run")

    def peer(user: str, **endpoints) -> ZenohBus:
        return ZenohBus(session, ZenohConfig.of_run(session, load(path, user), **endpoints))

    launcher = peer("launcher", listen=(hub,))
    slave = peer("slave", listen=(slave_ep,), connect=(hub,))
    # both open their links to the slave, which so knows who they are
    master = peer("master", connect=(slave_ep,))
    recorder = peer("recorder", connect=(slave_ep,))
    got: list[tuple[str, object]] = []
    slave.subscribe("master/object_cmd", lambda k, m, t: got.append((k, m)))
    slave.subscribe("master/force_thumb", lambda k, m, t: got.append((k, m)))
    # a peer without credentials, connected to the hub, listening to everything
    seen: list[str] = []
    intruder = zenoh.open(ZenohConfig(connect=(hub,)).to_zenoh())
    tap = intruder.declare_subscriber("**", lambda s: seen.append(str(s.key_expr)))
    try:
        # a client without credentials cannot open a session at all
        with pytest.raises(zenoh.ZError):
            zenoh.open(ZenohConfig(connect=(hub,), mode="client").to_zenoh())
        time.sleep(0.5)  # subscriptions propagate
        forged = ForceCommand(f_Nm=[12.0, 0.0, 0.0], seq=10**6, stamp=0.0)
        for i in range(20):
            master.publish("master/object_cmd", ObjectCommand(o_m=[0.0, 0.0, 0.0], d_m=0.05,
                                                              seq=i + 1, stamp=0.0))
            recorder.publish("master/force_thumb", forged)  # another user's key
            intruder.put(f"teleop/{session}/master/force_thumb", forged.encode())
        assert _wait(lambda: (slave.poll(0.0) or True) and len(got) >= 20)
        time.sleep(0.3)
        slave.poll(0.0)
        assert {k for k, _ in got} == {"master/object_cmd"}, got[:3]
        assert len(got) == 20
        # the intruder sees only its own puts, delivered locally, never the run's messages
        assert set(seen) <= {f"teleop/{session}/master/force_thumb"}
        assert len(seen) == 20
    finally:
        tap.undeclare()
        intruder.close()
        for bus in (recorder, master, slave, launcher):
            bus.close()


@pytest.mark.slow
def test_an_intruder_against_a_realtime_run_sees_and_changes_nothing(tmp_path):
    hub = f"tcp/127.0.0.1:{free_loopback_port()}"
    seen: list[str] = []
    stop = threading.Event()
    state: dict[str, object] = {}

    def intrude(session: str) -> None:
        z = zenoh.open(ZenohConfig(connect=(hub,)).to_zenoh())
        sub = z.declare_subscriber("**", lambda s: seen.append(str(s.key_expr)))
        forged = ForceCommand(f_Nm=[12.0, 0.0, 0.0], seq=10**6, stamp=0.0).encode()
        cmd = ObjectCommand(o_m=[0.05, 0.0, 0.0], d_m=0.08, seq=10**6, stamp=0.0).encode()
        n = 0
        while not stop.is_set():
            z.put(f"teleop/{session}/master/force_thumb", forged)
            z.put(f"teleop/{session}/master/object_cmd", cmd)
            n += 1
            time.sleep(0.002)
        state["sent"] = n
        sub.undeclare()
        z.close()

    def on_started(procs):
        session = next(a.decode() for p in procs.values()
                       for a in _next_after(p.pid, b"--session"))
        state["session"] = session
        threading.Thread(target=intrude, args=(session,), daemon=True).start()

    result = run_realtime(SCENARIO, ["scenario.duration_s=3", "master.rate_hz=500"], tmp_path,
                          on_started=on_started, listen=hub)
    stop.set()
    time.sleep(0.1)
    assert result.exit_code == 0, result.message
    assert state.get("sent", 0) > 100
    own = {f"teleop/{state['session']}/master/force_thumb",
           f"teleop/{state['session']}/master/object_cmd"}
    assert set(seen) <= own  # nothing of the run reached the intruder
    forces = np.array([msg.f_Nm for key, msg, _ in read_recording(result.recording)
                       if key == "master/force_thumb"])
    assert forces.size and np.abs(forces).max() < 2.0  # holding: no forged 12 N
    assert not result.loop_stats["master"].faults


def _next_after(pid: int, flag: bytes) -> list[bytes]:
    with open(f"/proc/{pid}/cmdline", "rb") as f:
        argv = f.read().split(b"\0")
    return [argv[argv.index(flag) + 1]] if flag in argv else []
