"""The IPC on the simulated DLR-HIT Hand II and its cube (MuJoCo): hold, stiffness to an
external force against the designed K_eff (IPC paper eq. 20), the step response of the
desired object position, the config rule and teleoperation through it (lockstep).

Run with ``-s`` for the numbers (docs/controllers.md quotes them).
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from contract.errors import ExitCode, ParamError
from slave_hand.config import SlaveConfig
from slave_hand.dlr_torque_plugin import DlrTorqueHand
from slave_hand.registry import build_hand
from slave_hand.torque_control import TorqueController
from teleop_app.cli import main

ROOT = Path(__file__).resolve().parents[1]
DECIMATION = 5  # physics steps per mapping cycle (1 kHz / 200 Hz)
STEP_M = 0.01


@pytest.fixture(scope="module")
def hand() -> DlrTorqueHand:
    h = build_hand(SlaveConfig(controller="ipc"))
    assert isinstance(h, DlrTorqueHand) and isinstance(h.controller, TorqueController)
    return h


def _run(hand: DlrTorqueHand, n: int, force_Ns: np.ndarray | None = None,
         goal_step: np.ndarray | None = None) -> np.ndarray:
    """From the settled grasp: n physics steps with a constant force on the cube and the
    goal stepped at the start; the cube's positions (n, 3)."""
    hand.acquire()
    d, sim = hand.sim.d, hand.sim
    body = mujoco.mj_name2id(sim.m, mujoco.mjtObj.mjOBJ_BODY, "object")
    d.xfrc_applied[:] = 0.0
    if force_Ns is not None:
        d.xfrc_applied[body, :3] = force_Ns
    step, zero = np.zeros(7), np.zeros(7)
    if goal_step is not None:
        step[:3] = goal_step
    out = np.empty((n, 3))
    try:
        for k in range(n):
            if k % DECIMATION == 0:
                hand.apply(step if k == 0 else zero)
            sim.step()
            out[k] = hand.object_pose()[:3]
    finally:
        d.xfrc_applied[:] = 0.0
    return out


def test_taking_over_the_grasp_moves_nothing(hand: DlrTorqueHand) -> None:
    p = _run(hand, 500)
    assert np.abs(p - p[0]).max() < 5e-5
    assert hand.read_contacts().touching.all()


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_static_stiffness_matches_the_designed_effective_stiffness(hand: DlrTorqueHand,
                                                                   axis: int) -> None:
    """0.5 N on the cube along an axis of {N_s}: the static displacement is the designed
    K_eff⁻¹ w within 20 % (IPC paper eq. 17)."""
    base = _run(hand, 800)
    F = np.zeros(3)
    F[axis] = 0.5
    moved = _run(hand, 800, force_Ns=F)[-1] - base[-1]
    predicted = np.linalg.solve(hand.controller.stiffness(), np.concatenate([F, np.zeros(3)]))
    k_measured = F[axis] / moved[axis]
    k_designed = F[axis] / predicted[axis]
    print(f"axis {axis}: measured {k_measured:.0f} N/m, designed {k_designed:.0f} N/m, "
          f"K_eff,{axis}{axis} {hand.controller.stiffness()[axis, axis]:.0f} N/m")
    assert abs(k_measured / k_designed - 1.0) < 0.2
    assert hand.read_contacts().touching.all()


@pytest.mark.parametrize(("axis", "sign"), [(0, 1), (0, -1), (1, 1), (1, -1), (2, 1)])
def test_a_10_mm_step_of_the_goal_settles_well_damped(hand: DlrTorqueHand, axis: int,
                                                      sign: int) -> None:
    """Overshoot ≤ 10 %, within 5 % of the final value after ≤ 300 ms (IPC paper: 250 ms),
    the final value within 10 % of the step (the tips roll on the cube: the paper's
    assumption 3), the cube still held. (−z: the thumb's medial joint reaches its stop
    at ≈ 8 mm.)"""
    n = 1000
    base = _run(hand, n)
    dp = np.zeros(3)
    dp[axis] = sign * STEP_M
    x = (_run(hand, n, goal_step=dp)[:, axis] - base[:, axis]) * sign
    final = x[-1]
    overshoot = max(0.0, (x.max() - final) / final)
    outside = np.flatnonzero(np.abs(x - final) > 0.05 * final)
    t_settle = (outside[-1] + 1) * 1e-3 if outside.size else 0.0
    print(f"axis {axis} {sign:+d}: final {final * 1e3:.2f} mm, overshoot {overshoot:.1%}, "
          f"settled (5 %) in {t_settle * 1e3:.0f} ms")
    assert hand.read_contacts().touching.all()
    assert abs(final / STEP_M - 1.0) < 0.1
    assert overshoot <= 0.10
    assert t_settle <= 0.300


def test_the_torque_sensors_still_see_the_contact_loads(hand: DlrTorqueHand) -> None:
    """λ = (Jᵀ)# τ of the sensed torques is the true contact force (telemanipulation
    eq. 12), under the IPC as under joint impedance."""
    _run(hand, 300)
    reader = hand.read_contacts()
    J = hand.contact_jacobian(reader.point)
    lam = np.linalg.lstsq(J.T, hand.sensed_torques(), rcond=None)[0]
    np.testing.assert_allclose(lam, reader.force.reshape(-1), atol=0.05)


def test_a_torque_controller_needs_the_dlr_hand() -> None:
    with pytest.raises(ParamError, match="slave.controller"):
        SlaveConfig(hand="soft_pinch", controller="ipc").validate()


def test_the_cli_rejects_ipc_on_the_pinch_with_exit_2(tmp_path, capsys) -> None:
    code = main(["run", str(ROOT / "scenarios" / "pinch_step.toml"), "--lockstep",
                 "--out", str(tmp_path / "o"), "--set", "slave.controller=ipc"])
    assert code == ExitCode.INPUT
    assert "slave.controller" in capsys.readouterr().err
