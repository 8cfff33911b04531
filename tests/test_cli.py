"""CLI contract: exit codes, messages naming file and key, --set, summary.json, export columns."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from contract.errors import ExitCode
from contract.messages import ObjectCommand, ObjectFeedback
from teleop_app.cli import main
from teleop_app.export import MASTER_COLUMNS, TIMING_COLUMNS, load_streams

ROOT = Path(__file__).resolve().parents[1]
HOLD = ROOT / "scenarios" / "hold.toml"
SLAVE_FINGER_COLUMNS = [f"{f}_{kind}{a}" for f in ("thumb", "index", "middle")
                        for kind in ("f", "est_f") for a in "xyz"]


def header(path: Path) -> list[str]:
    with path.open(newline="") as fh:
        return next(csv.reader(fh))


def rows(path: Path) -> list[list[str]]:
    with path.open(newline="") as fh:
        return list(csv.reader(fh))[1:]


@pytest.fixture(scope="module")
def hold_run(tmp_path_factory):
    """One short lockstep run of hold.toml with the report, shared by the tests below."""
    out = tmp_path_factory.mktemp("hold")
    code = main(["run", str(HOLD), "--lockstep", "--out", str(out),
                 "--set", "scenario.duration_s=1.5", "--set", "expect.internal_force_range_n="
                 "[0.5, 4.0]"])
    return code, out


def test_run_exits_0_and_writes_recording_summary_and_report(hold_run, capsys):
    code, out = hold_run
    assert code == ExitCode.OK
    assert (out / "recording.mcap").stat().st_size > 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["exit_code"] == 0 and summary["message"] == "ok"
    assert summary["scenario"]["scenario"]["duration_s"] == 1.5
    assert summary["scenario"]["overrides"][0] == "scenario.duration_s=1.5"
    assert summary["scenario"]["path"] == str(HOLD)
    assert {"python", "teleop", "mujoco", "mcap", "eclipse-zenoh"} <= set(summary["versions"])
    checks = {c["name"]: c for c in summary["expectations"]}
    assert set(checks) == {"object_not_dropped", "rendered_force_max_n",
                           "internal_force_range_n"}
    for c in checks.values():
        assert c["passed"] is True and c["measured"] is not None and c["limit"] is not None
    assert 0 < checks["rendered_force_max_n"]["measured"] <= 12.0
    lo, hi = checks["internal_force_range_n"]["measured"]
    assert 0.5 <= lo <= hi <= 4.0
    stats = {s["node"]: s for s in summary["loop_stats"]}
    assert set(stats) == {"thumb", "index", "master", "slave"}
    assert stats["master"]["cycles"] == 1500
    assert summary["runner"]["mode"] == "lockstep"
    files = sorted(p.name for p in (out / "report").iterdir())
    assert any(f.endswith(".png") for f in files) and "report.json" in files
    assert [str(out / "report" / f) for f in files] == sorted(summary["files"]["report"])


def test_export_writes_the_documented_columns(hold_run, tmp_path):
    _, out = hold_run
    assert main(["export", str(out / "recording.mcap"), "--csv", str(tmp_path)]) == ExitCode.OK
    assert header(tmp_path / "master.csv") == list(MASTER_COLUMNS)
    assert MASTER_COLUMNS == (
        "t thumb_x thumb_y thumb_z index_x index_y index_z thumb_fx thumb_fy thumb_fz "
        "index_fx index_fy index_fz vo_x vo_y vo_z d_m").split()
    assert header(tmp_path / "slave.csv") == (
        "t object_x object_y object_z object_qw object_qx object_qy object_qz "
        "vo_x vo_y vo_z internal_force").split() + SLAVE_FINGER_COLUMNS
    assert header(tmp_path / "timing.csv") == TIMING_COLUMNS
    master, slave = rows(tmp_path / "master.csv"), rows(tmp_path / "slave.csv")
    # master telemetry every master cycle from the first with both device states (the
    # devices publish their first state at t = 0, the master reads it at 1 ms)
    assert len(master) == 1499
    assert len(slave) == 300  # slave telemetry at f_s = 200 Hz
    t = [float(r[0]) for r in master]
    assert t == sorted(t) and t[0] == pytest.approx(0.001) and t[-1] == pytest.approx(1.499)
    d_m = [float(r[-1]) for r in master]
    assert all(0.05 < d < 0.08 for d in d_m)  # thimbles about 6 cm apart, from the first row
    quat = [[float(x) for x in r[4:8]] for r in slave]
    assert all(abs(sum(q * q for q in qq) - 1.0) < 1e-6 for qq in quat)


def test_export_writes_passivity_csv_with_the_tanks_and_the_wire_energy(hold_run, tmp_path):
    """hold.toml runs the default energy tanks: passivity.csv has the documented columns, and its
    energy in flight agrees with the packets recorded on the wire."""
    _, out = hold_run
    assert main(["export", str(out / "recording.mcap"), "--csv", str(tmp_path)]) == ExitCode.OK
    assert header(tmp_path / "passivity.csv") == (
        "t master_tank_j slave_tank_j energy_in_flight_j master_scale slave_scale "
        "channel_energy_j").split()
    table = [[float(x) for x in r] for r in rows(tmp_path / "passivity.csv")]
    assert len(table) >= 1490  # every master telemetry once a slave telemetry exists
    t, h_m, h_s, flight, g_m, g_s, channel = zip(*table, strict=True)
    assert list(t) == sorted(t)
    assert min(h_m) >= 0.01 - 1e-9 and min(h_s) >= 0.01 - 1e-9 and max(h_m + h_s) <= 0.2
    assert all(0.0 <= g <= 1.0 for g in g_m + g_s)
    # zero delay: what is in flight is at most the packets of the last two f_s cycles
    assert all(-1e-12 <= f <= 4 * 5e-4 for f in flight)
    streams = load_streams(out / "recording.mcap")
    wire = sum(m.energy_j for key in ("master/object_cmd", "slave/object_feedback")
               for _, m in streams[key] if isinstance(m, ObjectCommand | ObjectFeedback))
    last_m = streams["master/telemetry"][-1][1].passivity
    last_s = streams["slave/telemetry"][-1][1].passivity
    assert wire == pytest.approx(last_m["sent_j"] + last_s["sent_j"], abs=1e-12)
    assert flight[-1] == pytest.approx(wire - last_m["received_j"] - last_s["received_j"],
                                       abs=1e-12)
    assert channel[-1] == pytest.approx(last_m["port_out_j"] - last_m["port_in_j"]
                                        + last_s["port_out_j"] - last_s["port_in_j"])


def test_expectation_failure_exits_1_with_the_measured_value(tmp_path, capsys):
    code = main(["run", str(HOLD), "--lockstep", "--no-report", "--out", str(tmp_path),
                 "--set", "scenario.duration_s=0.5", "--set", "expect.rendered_force_max_n=1e-3",
                 "--set", "expect.internal_force_range_n=[0.0, 100.0]"])
    assert code == ExitCode.EXPECTATIONS
    summary = json.loads((tmp_path / "summary.json").read_text())
    failed = [c for c in summary["expectations"] if not c["passed"]]
    assert [c["name"] for c in failed] == ["rendered_force_max_n",
                                           "internal_force_range_n"]
    assert failed[0]["measured"] > 1e-3
    assert "no held sample after 1 s" in failed[1]["detail"]
    assert "expectations failed: rendered_force_max_n" in summary["message"]
    assert "FAIL rendered_force_max_n" in capsys.readouterr().out
    assert not (tmp_path / "report").exists()


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--set", "network.loss=2"], "hold.toml: network.loss: 2 must be <= 1"),
        (["--set", "network.lost=0.1"], "hold.toml: network.lost: unknown key"),
        (["--set", "scenario.duration_s=nan"], "hold.toml: scenario.duration_s: nan is not a"),
        (["--set", "oops"], "hold.toml: --set 'oops': expected table.key=value"),
        (["--dashboard"], "hold.toml: --dashboard: needs the realtime runner"),
    ],
)
def test_invalid_input_exits_2_naming_the_key(tmp_path, capsys, args, needle):
    code = main(["run", str(HOLD), "--lockstep", "--out", str(tmp_path / "o"), *args])
    assert code == ExitCode.INPUT
    err = capsys.readouterr().err
    assert err.startswith("teleop run: error: ") and needle in err
    assert not (tmp_path / "o").exists()


def test_invalid_scenario_file_exits_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(HOLD.read_text().replace("friction = 1.0", "friction = -1.0"))
    assert main(["run", str(bad), "--lockstep", "--out", str(tmp_path / "o")]) == ExitCode.INPUT
    assert f"{bad}: object.friction: -1.0 must be > 0" in capsys.readouterr().err
    assert main(["run", str(tmp_path / "none.toml")]) == ExitCode.INPUT
    assert "cannot read" in capsys.readouterr().err


def test_an_empty_scenario_file_exits_2(tmp_path, capsys):
    empty = tmp_path / "empty.toml"
    empty.write_text("# nothing here\n")
    assert main(["run", str(empty), "--lockstep", "--out", str(tmp_path / "o")]) == ExitCode.INPUT
    assert f"{empty}: empty" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_an_output_path_that_cannot_be_written_exits_2_naming_the_option(hold_run, tmp_path,
                                                                          capsys):
    _, run_dir = hold_run
    recording = str(run_dir / "recording.mcap")
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    cases = [
        (["run", str(HOLD), "--lockstep", "--out", "/proc/x"], "--out /proc/x: cannot write"),
        (["run", str(HOLD), "--lockstep", "--out", str(a_file)], "is not a directory"),
        (["export", recording, "--csv", "/proc/x"], "--csv /proc/x: cannot write"),
        (["report", recording, "--out", str(a_file)], f"--out {a_file}: exists and is not"),
        (["dashboard", "--replay", recording, "--screenshot", "/proc/x/y.png"],
         "--screenshot /proc/x/y.png: its directory"),
    ]
    for args, needle in cases:
        assert main(args) == ExitCode.INPUT, args
        assert needle in capsys.readouterr().err, args
    assert a_file.read_text() == "x"


def test_version_prints_the_installed_version(capsys):
    assert main(["--version"]) == ExitCode.OK
    assert capsys.readouterr().out.startswith("teleop ")


@pytest.mark.parametrize("command", [["export", "--csv"], ["report", "--out"]])
def test_missing_or_corrupt_recording_exits_2(tmp_path, capsys, command):
    name, flag = command
    assert main([name, str(tmp_path / "none.mcap"), flag, str(tmp_path / "o")]) == ExitCode.INPUT
    assert "none.mcap: no such recording" in capsys.readouterr().err
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n garbage")
    assert main([name, str(bad), flag, str(tmp_path / "o")]) == ExitCode.INPUT
    assert f"teleop {name}: error: {bad}: not an MCAP recording" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_the_installed_entry_point_exits_2_on_bad_input(tmp_path):
    proc = subprocess.run(
        [str(Path(sys.executable).parent / "teleop"), "run", str(HOLD), "--lockstep",
         "--set", "object.shape=cone"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == ExitCode.INPUT
    assert "hold.toml: object.shape: 'cone' is not one of box, sphere" in proc.stderr


def test_analyze_prints_the_wall_box_of_the_grasp(tmp_path, capsys):
    """The box around o_m0 the slave grasp allows (mm, {N_m}): it contains the start, is far
    inside the ±40 mm default for a 3 cm cube, and a motion scale of 2 halves it (the master
    reach is the slave reach / s; the settled grasp does not depend on s) down to the 2 mm
    smallest half-width."""
    out1, out2 = tmp_path / "a.json", tmp_path / "b.json"
    assert main(["analyze", str(HOLD), "--json", str(out1)]) == ExitCode.OK
    text = capsys.readouterr().out
    assert "walls in {N_m} relative to the start o_m0" in text
    w = json.loads(out1.read_text())["walls"]
    assert w["unit"] == "mm" and len(w["lower"]) == len(w["upper"]) == 3
    for axis, lo, hi in zip("xyz", w["lower"], w["upper"], strict=True):
        assert -40.0 < lo <= -2.0 and 2.0 <= hi < 40.0
        assert f"  {axis}  {lo:+7.1f} .. {hi:+7.1f} mm" in text
    assert main(["analyze", str(HOLD), "--json", str(out2),
                 "--set", "slave.motion_scale=2.0"]) == ExitCode.OK
    half = json.loads(out2.read_text())["walls"]
    # ... down to the 2 mm smallest half-width (the −z_m face, 3.9 mm at s = 1)
    assert half["lower"] == pytest.approx([min(0.5 * x, -2.0) for x in w["lower"]], rel=1e-9)
    assert half["upper"] == pytest.approx([max(0.5 * x, 2.0) for x in w["upper"]], rel=1e-9)
    assert half["lower"][2] == -2.0 and w["lower"][2] < -3.5


def test_analyze_reports_the_initial_grasp(tmp_path, capsys):
    out = tmp_path / "a.json"
    assert main(["analyze", str(HOLD), "--json", str(out)]) == ExitCode.OK
    text = capsys.readouterr().out
    assert "3 hard-finger contacts, 9 joints" in text
    a = json.loads(out.read_text())
    # three hard-finger contacts on a cube: G is 6 x 9 of rank 6, so dim N(G) = 3; a full-rank
    # 9 x 9 J makes every internal force controllable (E = N(G)) and Γ 6-dimensional
    assert (a["rank_G"], a["internal_force_dim"], a["controllable_internal_dim"]) == (6, 3, 3)
    assert a["force_closure"] and a["rigid_body_dim"] == 6
    assert a["closure_orthogonality"] < 1e-9
    points = a["contact_points_Ns"]
    assert len(points) == 3
    # the contacts lie on the 3 cm cube: pairwise distances between 1 and 4.3 cm
    import numpy as np

    p = np.array(points)
    d = [np.linalg.norm(p[i] - p[j]) for i in range(3) for j in range(i + 1, 3)]
    assert all(0.01 < x < 0.043 for x in d)


def test_a_huge_scenario_file_exits_2_before_it_is_parsed(tmp_path, capsys):
    from teleop_app.scenario import MAX_SCENARIO_BYTES

    huge = tmp_path / "huge.toml"
    with huge.open("wb") as f:  # sparse: nothing is written, nothing parsed
        f.truncate(MAX_SCENARIO_BYTES + 1)
    assert main(["run", str(huge), "--lockstep", "--out", str(tmp_path / "o")]) == ExitCode.INPUT
    assert f"{huge}: 4.0 MiB, larger than the 4 MiB a scenario file may be" in \
        capsys.readouterr().err


def test_verbose_after_the_subcommand_and_the_exit_codes_in_the_help(tmp_path, capsys):
    code = main(["analyze", str(ROOT / "scenarios" / "hold.toml"), "-v"])
    assert code == ExitCode.OK
    assert main(["--help"]) == 0
    top = capsys.readouterr().out
    assert main(["run", "--help"]) == 0
    sub = capsys.readouterr().out
    for text in (top, sub):
        flat = " ".join(text.split())
        assert "exit codes: 0 ok, 1 an expectation failed, 2 invalid input" in flat
        assert "3 runtime fault" in flat


def test_the_help_imports_only_what_the_command_needs():
    """``teleop --help`` imports no subcommand (and no numpy); ``teleop run --help`` the run's
    module and not the dashboard's Qt; every subcommand still shows its options."""
    probe = textwrap.dedent("""
        import contextlib, io, sys
        from teleop_app.cli import main
        with contextlib.redirect_stdout(io.StringIO()) as out:
            main(sys.argv[1:])
        mods = sys.modules
        print("teleop_app.run" in mods, "numpy" in mods, "gui.cli" in mods, "PySide6" in mods)
        print(out.getvalue())
    """)

    def probe_of(*argv):
        done = subprocess.run([sys.executable, "-c", probe, *argv], capture_output=True,
                              text=True, cwd=ROOT, check=True)
        flags, _, text = done.stdout.partition("\n")
        return flags.split(), text

    flags, text = probe_of("--help")
    assert flags == ["False", "False", "False", "False"], flags
    assert all(name in text for name in ("run", "node", "dashboard", "soak"))
    flags, text = probe_of("run", "--help")
    assert flags[0] == "True" and flags[2:] == ["False", "False"], flags
    assert "--lockstep" in text and "--realtime" in text
