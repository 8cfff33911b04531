"""``teleop model``: a scenario's composed MuJoCo model written out as one MJCF file."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import mujoco
import numpy as np

from contract.errors import ExitCode
from slave_hand.config import ObjectConfig
from slave_hand.model import OBJECT_BODY, OBJECT_GEOM, load_hand
from slave_hand.pinch_model import load_pinch
from teleop_app.cli import main

ROOT = Path(__file__).resolve().parents[1]


def test_the_written_model_is_the_one_a_run_simulates(tmp_path, capsys):
    """The hand with the scenario's object (here a 4 cm sphere): MuJoCo loads the file, and
    it compiles to the run's model up to the 6 significant digits MJCF text keeps."""
    out = tmp_path / "scene.xml"
    assert main(["model", str(ROOT / "scenarios" / "hold.toml"), "--set", "object.size_m=0.04",
                 "--set", "object.shape=sphere", "--out", str(out)]) == ExitCode.OK
    assert capsys.readouterr().out.strip() == str(out)
    written = mujoco.MjModel.from_xml_path(str(out))
    run = load_hand(dataclasses.replace(ObjectConfig(), size=0.04, shape="sphere")).mj
    assert (written.nq, written.nbody, written.ngeom, written.neq, written.nu) == (
        run.nq, run.nbody, run.ngeom, run.neq, run.nu)
    for name in ("body_pos", "body_quat", "geom_size", "geom_pos", "jnt_range", "eq_data",
                 "actuator_forcerange", "body_mass"):
        np.testing.assert_allclose(getattr(written, name), getattr(run, name), atol=1e-5,
                                   err_msg=name)
    geom = mujoco.mj_name2id(written, mujoco.mjtObj.mjOBJ_GEOM, OBJECT_GEOM)
    body = mujoco.mj_name2id(written, mujoco.mjtObj.mjOBJ_BODY, OBJECT_BODY)
    assert written.geom_type[geom] == mujoco.mjtGeom.mjGEOM_SPHERE
    assert written.geom_size[geom][0] == 0.02
    np.testing.assert_allclose(written.body_pos[body], ObjectConfig().position, atol=1e-9)


def test_the_pinch_scene_and_bad_outputs(tmp_path, capsys):
    out = tmp_path / "pinch.xml"
    assert main(["model", str(ROOT / "scenarios" / "pinch_step.toml"), "--out",
                 str(out)]) == ExitCode.OK
    written = mujoco.MjModel.from_xml_path(str(out))
    assert written.nq == load_pinch().mj.nq == 5
    assert main(["model", str(ROOT / "scenarios" / "hold.toml"), "--out",
                 str(tmp_path)]) == ExitCode.INPUT  # a directory
    assert "is a directory" in capsys.readouterr().err
    assert main(["model", str(ROOT / "scenarios" / "hold.toml"), "--set", "object.size_m=9",
                 "--out", str(out)]) == ExitCode.INPUT
