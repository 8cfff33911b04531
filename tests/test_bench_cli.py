"""`teleop bench`: the CLI runs the mapping section and writes the JSON report."""

import json

import pytest

from contract.errors import ExitCode
from teleop_app.cli import main


def test_bench_mapping_quick_writes_json(tmp_path, capsys):
    out = tmp_path / "bench" / "result.json"
    assert main(["bench", "--only", "mapping", "--quick", "--json", str(out)]) == ExitCode.OK
    report = json.loads(out.read_text())
    assert report["schema"] == 1 and report["quick"] is True
    assert set(report["sections"]) == {"mapping"}
    mapping = report["sections"]["mapping"]
    names = {c["name"] for c in mapping["cases"]}
    for nc in (2, 3, 4, 5):
        assert f"cycle nc={nc} nq={3 * nc}" in names and f"naive nc={nc} nq={3 * nc}" in names
    for case in mapping["cases"]:
        assert case["n"] == 300 and 0 < case["p50_us"] <= case["p99_us"]
    assert set(mapping["by_contacts"]) == {"2", "3", "4", "5"}
    assert mapping["by_contacts"]["3"]["speedup_p50"] > 0
    table = capsys.readouterr().out
    assert "cycle nc=3 nq=9" in table and "p50 µs" in table


def test_bench_rejects_an_unknown_section(capsys):
    assert main(["bench", "--only", "nonsense", "--quick"]) == ExitCode.INPUT
    assert "nonsense" in capsys.readouterr().err


def test_bench_transparency_on_one_cell_writes_finite_metrics(tmp_path, capsys, monkeypatch):
    """The transparency section narrowed to one cell: every documented field is there and
    finite (the transparency targets themselves are tested elsewhere)."""
    import math

    monkeypatch.setenv("TELEOP_BENCH_TRANSPARENCY", "tanks:0:squeeze")
    monkeypatch.setenv("TELEOP_BENCH_JOBS", "1")
    out = tmp_path / "t.json"
    assert main(["bench", "--only", "transparency", "--json", str(out)]) == ExitCode.OK
    section = json.loads(out.read_text())["sections"]["transparency"]
    assert section["grid"]["modes"] == ["tanks"] and section["grid"]["delays_ms"] == [0.0]
    assert list(section["grid"]["motions"]) == ["squeeze"]
    (cell,) = section["cells"]
    assert (cell["controller"], cell["mode"], cell["delay_ms"], cell["motion"]) == (
        "object_mapping", "tanks", 0.0, "squeeze")
    for key in ("tracking_rms_mm", "tracking_max_mm", "lag_max_mm", "return_mm", "return_deg",
                "rotation_error_max_deg", "grip_variation", "force_error",
                "rendered_internal_n", "cpu_s"):
        assert isinstance(cell[key], float) and math.isfinite(cell[key]), key
    assert cell["force_error"] == 0.0  # the 0 ms run is its own reference
    assert len(cell["rendered_sum_Nm"]) == 3 and all(map(math.isfinite, cell["rendered_sum_Nm"]))
    # settle_s is a finite time, or null when the cube had not settled by the end of the run
    assert cell["settled"] is (cell["settle_s"] is not None)
    assert cell["settle_s"] is None or math.isfinite(cell["settle_s"])
    assert isinstance(cell["held"], bool)
    table = capsys.readouterr().out
    assert "transparency:" in table and "F err" in table and "squeeze" in table
    assert "p50 µs" not in table  # no timing rows: no empty timing table


def test_bench_transparency_rejects_an_unknown_motion(capsys, monkeypatch):
    monkeypatch.setenv("TELEOP_BENCH_TRANSPARENCY", "tanks:0:wiggle")
    assert main(["bench", "--only", "transparency"]) == ExitCode.INPUT
    assert "wiggle" in capsys.readouterr().err


@pytest.mark.parametrize(("spec", "named"), [("tanks:0:squeeze:pid", "pid"),
                                              ("tanks:0:squeeze:ipc:x", "MODES")])
def test_bench_transparency_rejects_an_unknown_controller(capsys, monkeypatch, spec, named):
    monkeypatch.setenv("TELEOP_BENCH_TRANSPARENCY", spec)
    assert main(["bench", "--only", "transparency"]) == ExitCode.INPUT
    assert named in capsys.readouterr().err


def test_force_error_and_a_faulted_cell_without_running_anything():
    import math

    from teleop_app.bench.transparency import cell_row, metrics_table
    from teleop_app.transparency import Transparency, force_error, with_force_error

    base = Transparency(*([0.0] * 12), rendered_sum_Nm=(0.3, 0.4, 0.0), force_error=math.nan,
                        streams=None, rendered_internal_n=2.0)
    run = base._replace(rendered_sum_Nm=(0.3, 0.4, 0.5), rendered_internal_n=1.5)
    assert force_error(run, base) == 1.0  # ‖(0, 0, 0.5)‖ / ‖(0.3, 0.4, 0)‖
    squeeze = base._replace(internal_forces=True)
    assert force_error(run, squeeze) == 0.25  # |1.5 − 2| / 2
    assert with_force_error(run, squeeze).force_error == 0.25
    assert math.isnan(force_error(run, base._replace(rendered_sum_Nm=(0.0, 0.0, 0.0))))
    cell = cell_row("off", 25.0, "tilt", None, 1.0, "fault: slave stale")
    assert cell["fault"] == "fault: slave stale" and cell["tracking_rms_mm"] is None
    assert metrics_table([cell])["rows"][0][-1] == "fault"
