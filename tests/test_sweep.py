"""``teleop sweep``: the grid's cells, their validation, a real study on the process pool,
its results.csv against single runs, and resuming."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from contract.errors import ExitCode, InputError
from gui.heatmap import heatmap_of
from teleop_app.cli import main
from teleop_app.recording import RECORDING
from teleop_app.sweep import CELLS, RESULTS, ROW, Cell, cells_of, parse_grid, parse_plot
from teleop_app.sweep import validate as validate_cells

ROOT = Path(__file__).resolve().parents[1]
HOLD = ROOT / "scenarios" / "hold.toml"
SHORT = ["scenario.duration_s=0.6"]


def test_the_grid_is_parsed_and_bad_forms_are_input_errors():
    assert parse_grid(["network.delay_ms=0, 50", "passivity.mode=tanks,tdpa"]) == {
        "network.delay_ms": ["0", "50"], "passivity.mode": ["tanks", "tdpa"]}
    for bad in (["network.delay_ms"], ["=1,2"], ["network.delay_ms=1,,2"],
                ["a.b=1", "a.b=2"], ["a.b=1,1"], []):
        with pytest.raises(InputError, match="--grid"):
            parse_grid(bad)


def test_the_cells_are_the_product_times_the_repeats_with_stable_ids():
    cells = cells_of({"a.x": ["1", "2"], "b.y": ["u", "v", "w"]}, repeat=2, base_seed=7)
    assert len(cells) == 12 and len({c.id for c in cells}) == 12
    assert cells[0] == Cell((("a.x", "1"), ("b.y", "u")), 7)
    assert cells[1].seed == 8 and cells[1].values == cells[0].values
    assert cells[0].overrides == ["a.x=1", "b.y=u", "scenario.seed=7"]
    again = cells_of({"b.y": ["u"], "a.x": ["1"]}, repeat=1, base_seed=7)[0]
    assert again.id != cells[0].id  # the id is the overrides', in their order
    assert cells_of({"a.x": ["1", "2"], "b.y": ["u", "v", "w"]}, 2, 7)[0].id == cells[0].id
    seeds = cells_of({"scenario.seed": ["3", "5"]}, 1, 0)
    assert [c.seed for c in seeds] == [3, 5] and seeds[0].values == ()
    with pytest.raises(InputError, match="--repeat"):
        cells_of({"scenario.seed": ["3"]}, 2, 0)


def test_the_heatmap_averages_the_repeats_and_leaves_missing_cells_empty():
    rows = [{"d": "0", "m": "tanks", "v": "1.0"}, {"d": "0", "m": "tanks", "v": "3.0"},
            {"d": "50", "m": "tanks", "v": "5.0"}, {"d": "0", "m": "tdpa", "v": ""},
            {"d": "50", "m": "tdpa", "v": "nan"}]
    heat = heatmap_of(rows, "d", "m", "v")
    assert (heat.x_values, heat.y_values) == (["0", "50"], ["tanks", "tdpa"])
    assert heat.values[0].tolist() == [2.0, 5.0] and np.isnan(heat.values[1]).all()
    with pytest.raises(InputError, match="'w' is not a column"):
        heatmap_of(rows, "d", "m", "w")
    grid = {"network.delay_ms": ["0"], "passivity.mode": ["tanks"]}
    assert parse_plot("x=network.delay_ms,y=passivity.mode,metric=t", grid) == (
        "network.delay_ms", "passivity.mode", "t")
    for bad in ("x=network.delay_ms,y=passivity.mode", "x=a.b,y=passivity.mode,metric=t"):
        with pytest.raises(InputError, match="--plot"):
            parse_plot(bad, grid)


def test_a_bad_cell_is_an_input_error_naming_it_before_anything_runs(tmp_path, capsys):
    cells = cells_of({"passivity.mode": ["tanks", "bogus"]}, 1, 0)
    with pytest.raises(InputError, match=r"cell passivity.mode=bogus scenario.seed=0: .*mode"):
        validate_cells(HOLD, SHORT, cells)
    code = main(["sweep", str(HOLD), "--grid", "passivity.mode=tanks,bogus",
                 "--out", str(tmp_path / "s")])
    assert code == ExitCode.INPUT
    assert "passivity.mode=bogus" in capsys.readouterr().err
    assert not (tmp_path / "s" / CELLS).exists()  # nothing ran
    assert main(["sweep", str(HOLD), "--grid", "x", "--out", str(tmp_path / "t")]) == 2
    assert main(["sweep", str(tmp_path / "none.toml"), "--grid", "a.b=1",
                 "--out", str(tmp_path / "u")]) == 2
    assert main(["sweep", str(HOLD), "--grid", "network.delay_ms=0", "--repeat", "0",
                 "--out", str(tmp_path / "v")]) == 2


@pytest.mark.slow
def test_a_study_on_the_pool_matches_single_runs_and_resumes(tmp_path, capsys):
    """Four cells (delay x mode) of a short hold on two workers: one row each, with the grid
    values, the expectations and the metrics; a cell's numbers equal a lone ``teleop run
    --lockstep`` of the same overrides (lockstep is deterministic); a rerun runs nothing."""
    out = tmp_path / "study"
    argv = ["sweep", str(HOLD), "--grid", "network.delay_ms=0,50",
            "--grid", "passivity.mode=tanks,tdpa", *(a for s in SHORT for a in ("--set", s)),
            "-j", "2", "--out", str(out)]
    plot = ["--plot", "x=network.delay_ms,y=passivity.mode,metric=tracking_rms_mm"]
    assert main([*argv, *plot]) == ExitCode.OK
    png = out / "heatmap-tracking_rms_mm-passivity.mode-network.delay_ms.png"
    assert png.is_file() and png.stat().st_size > 5000
    with (out / RESULTS).open() as f:
        rows = list(csv.DictReader(f))
    assert [(r["network.delay_ms"], r["passivity.mode"]) for r in rows] == [
        ("0", "tanks"), ("0", "tdpa"), ("50", "tanks"), ("50", "tdpa")]
    for r in rows:
        assert r["exit_code"] in ("0", "1") and float(r["wall_s"]) > 0
        assert float(r["rendered_force_max_n"]) > 0 and float(r["tracking_rms_mm"]) >= 0
        if r["passivity.mode"] == "tanks":  # the energy ledger is the tanks' (empty for TDPA)
            assert float(r["ledger_margin_min_j"]) >= -1e-9
        else:
            assert r["ledger_margin_min_j"] == ""
        assert "expect.object_not_dropped" in r and "expect.object_not_dropped.passed" in r
        cell_dir = out / CELLS / r["cell"]
        assert (cell_dir / ROW).is_file() and (cell_dir / "summary.json").is_file()
        assert not (cell_dir / RECORDING).exists()  # no --keep-recordings
    # one cell against a lone run with the same overrides
    lone = tmp_path / "lone"
    assert main(["run", str(HOLD), "--lockstep", "--no-report", "--out", str(lone),
                 *(a for s in [*SHORT, "network.delay_ms=50", "passivity.mode=tdpa",
                               "scenario.seed=0"] for a in ("--set", s))]) in (0, 1)
    import json
    expectations = json.loads((lone / "summary.json").read_text())["expectations"]
    for check in expectations:
        measured = "" if check["measured"] is None else str(check["measured"])
        assert rows[3][f"expect.{check['name']}"] == measured
    capsys.readouterr()
    assert main(argv) == ExitCode.OK  # resumed: nothing left to run
    assert "4/4 cells (4 already done" in capsys.readouterr().err
    with (out / RESULTS).open() as f:
        assert list(csv.DictReader(f)) == rows


@pytest.mark.slow
def test_the_same_study_on_a_dask_cluster_gives_the_pool_s_rows(tmp_path):
    """A LocalCluster (two worker processes) through ``--scheduler``: cell by cell the same
    rows as the local pool (all but the wall time); no scheduler there is exit 2."""
    distributed = pytest.importorskip("distributed")
    argv = ["sweep", str(HOLD), "--grid", "network.delay_ms=0,50", "--set", SHORT[0]]
    assert main([*argv, "-j", "2", "--out", str(tmp_path / "pool")]) == ExitCode.OK
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        assert main([*argv, "--scheduler", cluster.scheduler_address,
                     "--out", str(tmp_path / "dask")]) == ExitCode.OK

    def rows(name):
        with (tmp_path / name / RESULTS).open() as f:
            return [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(f)]

    assert rows("dask") == rows("pool") and len(rows("pool")) == 2
    assert main([*argv, "--scheduler", "tcp://127.0.0.1:9", "--out",
                 str(tmp_path / "none")]) == ExitCode.INPUT
