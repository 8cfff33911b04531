"""The object stiffness controller on the simulated DLR-HIT Hand II holding the 3 cm cube.

Each test builds the hand as the slave node does for ``slave.controller = "object_stiffness"``
(slave_hand.registry: the DLR hand under a torque controller), acquires the settled grasp, and
runs the two rates: ``set_goal`` once per slave mapping cycle (5 physics steps at 200 Hz), the
hand's physics step (the controller's ``torque_into`` into ``d.ctrl``, ``mj_step``) every
millisecond. The grip is MuJoCo's: the normal force of each pad on the cube, from the contact
solver.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from slave_hand.config import SlaveConfig
from slave_hand.contacts import ContactReader
from slave_hand.model import OBJECT_BODY
from slave_hand.object_stiffness_controller import ObjectStiffnessController
from slave_hand.registry import build_hand
from slave_hand.torque_control import ObjectGoal, TorqueController

CONFIG = SlaveConfig(controller="object_stiffness")
OS = CONFIG.object_stiffness
THUMB_PROXIMAL = 1  # actuated column of the thumb's proximal flexion


class Run(NamedTuple):
    grip: np.ndarray  # (steps,) smallest pad normal force on the cube, N (0: a pad lost it)
    q: np.ndarray  # (steps, 15) actuated joints
    tau_limit: np.ndarray  # (steps, 15) repelling torques of eq. 8


class Bench:
    """The settled grasp taken over by the controller; :meth:`run` steps both rates."""

    def __init__(self, config: SlaveConfig = CONFIG) -> None:
        self.plugin = plugin = build_hand(config)
        plugin.acquire()
        self.hand = hand = plugin.sim
        self.ctl = plugin.controller
        assert isinstance(self.ctl, ObjectStiffnessController)
        assert hand.torque_controller is self.ctl
        self.reader = ContactReader(hand.m, hand.hand.index, config.fingers)
        self.reader.read(hand.d)
        self.pose0 = hand.palm_T_object
        self.goal = self.start_goal = self.ctl.goal
        self.body = mujoco.mj_name2id(hand.m, mujoco.mjtObj.mjOBJ_BODY, OBJECT_BODY)
        self.decimation = config.mapping_decimation

    def normal_forces(self) -> np.ndarray:
        r = self.reader
        return np.where(r.touching, np.einsum("ij,ij->i", r.force, -r.normal), 0.0)

    def run(self, steps: int, wrench: np.ndarray | None = None) -> Run:
        hand, ctl = self.hand, self.ctl
        hand.d.xfrc_applied[self.body] = 0.0 if wrench is None else wrench
        grip, q, tau_limit = np.empty(steps), np.empty((steps, 15)), np.empty((steps, 15))
        for k in range(steps):
            if k % self.decimation == 0:
                ctl.set_goal(self.goal)
            q[k] = hand.q_act
            hand.step()  # the controller's torques, then mj_step
            tau_limit[k] = ctl.tau_limit  # made of q[k]
            self.reader.read(hand.d)
            grip[k] = self.normal_forces().min()
        return Run(grip, q, tau_limit)

    def moved(self, dx: tuple[float, float, float], rotvec: tuple[float, float, float],
              grip: float) -> ObjectGoal:
        pose = self.pose0.copy()
        pose[:3] += dx
        R = Rotation.from_rotvec(rotvec) * Rotation.from_quat(pose[3:], scalar_first=True)
        pose[3:] = R.as_quat(scalar_first=True)
        return ObjectGoal(pose, grip)


def _rotvec(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation vector of R_a R_bᵀ in {N_s}."""
    Ra, Rb = (Rotation.from_quat(p[3:], scalar_first=True) for p in (a, b))
    return (Ra * Rb.inv()).as_rotvec()


def test_it_is_a_torque_controller():
    bench = Bench()
    hand = bench.hand
    assert isinstance(bench.ctl, TorqueController)
    np.testing.assert_allclose(np.diag(bench.ctl.stiffness()),
                               [OS.k_translation] * 3 + [OS.k_rotation] * 3)
    # taking over moves nothing: the start grip is kept, the cube stays where it was
    run = bench.run(300)
    assert np.linalg.norm(hand.palm_T_object[:3] - bench.pose0[:3]) < 5e-5
    assert run.grip.min() > 0.95 * run.grip[0]


def test_grip_stays_above_the_minimum_while_moved_and_pushed():
    """R2 paper eq. 13: with a grip goal of 0 the least-loaded fingertip is held at the
    designed floor f_grip,min + grip_margin, and moving the cube (3 mm steps, 3° turns) or
    pushing it (0.3 N, 3 mN·m) never lets any pad's normal force drop below f_grip,min; the
    cube follows and stays grasped."""
    bench = Bench()
    hand = bench.hand
    f_min = OS.f_grip_min
    deg3 = np.radians(3.0)
    none = (0.0, 0.0, 0.0)
    steps = [(none, none),  # the grip goal alone: down to the floor
             ((0.003, 0.0, 0.0), none), ((0.0, -0.003, 0.0), none), ((0.0, 0.0, 0.003), none),
             (none, (deg3, 0.0, 0.0)), (none, (0.0, -deg3, 0.0)), (none, (0.0, 0.0, deg3)),
             ((0.002, 0.002, -0.002), (deg3, deg3, 0.0))]
    least = []
    for dx, rotvec in steps:
        bench.goal = bench.moved(dx, rotvec, 0.0)
        least.append(bench.run(300).grip.min())
        goal = bench.goal.palm_T_object
        assert np.linalg.norm(hand.palm_T_object[:3] - goal[:3]) < 0.5e-3
        assert np.linalg.norm(_rotvec(hand.palm_T_object, goal)) < np.radians(1.0)
    bench.goal = bench.moved((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0)
    for wrench in ([0.3, 0, 0, 0, 0, 0], [0, -0.3, 0, 0, 0, 0], [0, 0, -0.3, 0, 0, 0],
                   [0, 0, 0, 0.003, 0, 0], [0, 0, 0, 0, 0, -0.003]):
        least.append(bench.run(300, np.array(wrench, dtype=float)).grip.min())
    print("least grip per goal step and push, N:", np.round(least, 3))
    assert min(least) >= f_min, least
    assert least[0] == pytest.approx(f_min + OS.grip_margin, abs=0.02)  # the floor, measured
    assert bench.ctl.last.lam == pytest.approx(bench.ctl.last.lam_min)  # eq. 13 is what acts


def test_repelling_torques_keep_a_joint_off_its_limit():
    """R2 paper eq. 8: a goal 10 mm up drives the thumb's proximal flexion (0.15 rad at the
    grasp) towards its 0 rad stop. Without repulsion it lands on the stop; with it the torque
    grows as the joint enters the 0.1 rad zone and holds it off the stop, the cube grasped."""
    up = (0.0, 0.0, 0.010)
    free = dataclasses.replace(CONFIG, object_stiffness=dataclasses.replace(OS, k_limit=0.0))
    bench = Bench(free)
    bench.goal = bench.moved(up, (0.0, 0.0, 0.0), bench.start_goal.grip_n)
    unguarded = bench.run(1500)
    assert unguarded.q[:, THUMB_PROXIMAL].min() < 0.005  # on the stop

    bench = Bench()
    bench.goal = bench.moved(up, (0.0, 0.0, 0.0), bench.start_goal.grip_n)
    run = bench.run(1500)
    q, tau = run.q[:, THUMB_PROXIMAL], run.tau_limit[:, THUMB_PROXIMAL]
    assert q.min() > 0.05  # off the stop by more than half the zone
    assert run.grip.min() > OS.f_grip_min  # still grasped
    inside = q < OS.limit_zone
    assert inside.any() and (tau[~inside] == 0.0).all()
    order = np.argsort(q[inside])[::-1]  # from the zone's edge towards the stop
    assert np.all(np.diff(tau[inside][order]) >= 0.0) and tau[inside].max() > 0.05


def test_measured_object_stiffness_matches_the_design():
    """Push the held cube with 0.3 N along x, y, z of {N_s} and 3 mN·m about them; the static
    displacement from the unloaded hold gives the stiffness. The controller's own pose
    estimate (the fingertips) sees K_obj within 2 %; the cube itself within 20 % (the pads
    roll on the cube, so the fingertip-fitted pose and the cube's differ a little)."""
    bench = Bench()
    hand = bench.hand
    bench.run(500)
    base, base_est = hand.palm_T_object, bench.ctl.palm_T_estimate.copy()
    design = np.diag(bench.ctl.stiffness())
    for axis in range(6):
        wrench = np.zeros(6)
        wrench[axis] = 0.3 if axis < 3 else 0.003
        run = bench.run(800, wrench)
        now, est = hand.palm_T_object, bench.ctl.palm_T_estimate
        if axis < 3:
            d, d_est = now[axis] - base[axis], est[axis] - base_est[axis]
        else:
            d, d_est = _rotvec(now, base)[axis - 3], _rotvec(est, base_est)[axis - 3]
        k, k_est = wrench[axis] / d, wrench[axis] / d_est
        print(f"axis {axis}: design {design[axis]:g}, cube {k:.4g}, estimate {k_est:.4g}, "
              f"least grip {run.grip.min():.3f} N")
        assert k_est == pytest.approx(design[axis], rel=0.02)
        assert k == pytest.approx(design[axis], rel=0.20)
        assert run.grip.min() > OS.f_grip_min
        bench.run(600)
