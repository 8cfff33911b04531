"""The shipped experiments through each torque controller (``--set slave.controller=…``), in
lockstep: the whole system, master to slave and back, with the IPC or the R2 paper's object
stiffness controller holding the cube (docs/controllers.md).

- rigid_motion (telemanipulation Fig. 5): its expectations pass, the cube makes the 4 mm
  moves along the three axes within 1.5 mm RMS of the target, and the grip stays near its
  start (internal forces off);
- squeeze, squeeze_wide (telemanipulation Fig. 6): their expectations pass (the rendered
  internal force linear in the opening, R² ≥ 0.9), the wider grasp's slope the smaller.

Run with ``-s`` to see the measured numbers.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from contract.errors import ExitCode
from teleop_app.cli import main
from teleop_app.expectations import SlaveFrame, slave_series, tracking_error
from teleop_app.export import load_streams
from teleop_app.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
CONTROLLERS = ("ipc", "object_stiffness")


def run(scenario: str, controller: str, out: Path) -> dict:
    """`teleop run` of a shipped scenario with ``slave.controller``; its summary."""
    code = main(["run", str(ROOT / "scenarios" / f"{scenario}.toml"), "--lockstep",
                 "--no-report", "--out", str(out), "--set", f"slave.controller={controller}"])
    summary = json.loads((out / "summary.json").read_text())
    assert code == ExitCode.OK, summary["message"]
    return summary


def measured(summary: dict, name: str) -> dict:
    """The summary's check ``name``."""
    (check,) = [c for c in summary["expectations"] if c["name"] == name]
    return check


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_rigid_motion(tmp_path, controller):
    run("rigid_motion", controller, tmp_path)
    cfg = load_scenario(ROOT / "scenarios" / "rigid_motion.toml",
                        [f"slave.controller={controller}"]).configs
    streams = load_streams(tmp_path / "recording.mcap")
    err = tracking_error(streams, SlaveFrame(cfg.slave.R_Ns_Nm, cfg.slave.motion_scale))
    s = slave_series(streams)
    cube = s.p_object[s.held] - s.p_object[s.held][0]
    moved = np.ptp(cube, axis=0)
    # the largest error, ≈ 6 mm, is the master's start-up settling in the first 0.1 s
    assert np.all(moved > 0.0035), moved
    assert err.rms_m < 0.0015
    late = s.held & (s.t > 1.0)
    f = s.internal_force[late]
    # internal forces off: the grip stays near its start (object stiffness: raised only where
    # eq. 13's floor acts)
    assert f.min() > 0.9 * f[0] and f.max() < 1.3 * f[0]
    print(f"\n{controller} rigid_motion: tracking RMS {err.rms_m * 1e3:.2f} mm, max "
          f"{err.max_m * 1e3:.2f} mm; internal force {f.min():.2f}..{f.max():.2f} N")


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_squeeze_and_squeeze_wide(tmp_path, controller):
    slopes = {}
    for scenario in ("squeeze", "squeeze_wide"):
        check = measured(run(scenario, controller, tmp_path / scenario), "squeeze_r2_min")
        assert check["passed"] and check["measured"] >= 0.9, check
        slopes[scenario] = float(re.search(r"slope (-?[\d.]+) N/m", check["detail"])[1])
        print(f"\n{controller} {scenario}: R² {check['measured']:.4f} ({check['detail']})")
    # the wider grasp (larger s_f) maps the same opening to a smaller grip change
    assert slopes["squeeze"] < slopes["squeeze_wide"] < 0.0, slopes
