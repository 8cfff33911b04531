"""rigid_motion (telemanipulation Fig. 5) in lockstep with the slave under the object
stiffness controller (``--set slave.controller=object_stiffness``): the whole system, master
to slave and back, with the R2 paper's controller holding the cube.

Run with ``-s`` to see the measured numbers.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from teleop_app.expectations import SlaveFrame, slave_series, tracking_error
from teleop_app.export import load_streams
from teleop_app.run import run
from teleop_app.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
OVERRIDE = ["slave.controller=object_stiffness"]


def test_rigid_motion_under_object_stiffness(tmp_path):
    path = ROOT / "scenarios" / "rigid_motion.toml"
    code, summary = run(path, OVERRIDE, tmp_path, "lockstep", report=False)
    assert code == 0, summary["message"]
    cfg = load_scenario(path, OVERRIDE).configs
    assert cfg.slave.controller == "object_stiffness"
    streams = load_streams(tmp_path / "recording.mcap")
    err = tracking_error(streams, SlaveFrame(cfg.slave.R_Ns_Nm, cfg.slave.motion_scale))
    s = slave_series(streams)
    cube = s.p_object[s.held] - s.p_object[s.held][0]
    moved = np.ptp(cube, axis=0)
    # the cube made the 4 mm moves along the three axes, within 1.5 mm RMS of the target
    # (the largest error, ≈ 6 mm, is the master's start-up settling in the first 0.1 s)
    assert np.all(moved > 0.0035), moved
    assert err.rms_m < 0.0015
    late = s.held & (s.t > 1.0)
    f = s.internal_force[late]
    # internal forces off: the grip stays near its start, raised only where eq. 13's floor acts
    assert f.min() > 0.9 * f[0] and f.max() < 1.3 * f[0]
    print(f"\nobject_stiffness rigid_motion: tracking RMS {err.rms_m * 1e3:.2f} mm, max "
          f"{err.max_m * 1e3:.2f} mm; internal force {f.min():.2f}..{f.max():.2f} N")
