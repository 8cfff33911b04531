"""Transparency over operator paths nobody tuned for (lockstep, the product's own nodes).

Property-based: hypothesis draws operator motions inside the walls the slave computes from
its grasp (a translation in any direction, a tilt or twist of the thumb–index segment,
optionally a squeeze, at speeds up to 2–3 cm/s) and each run is held to the targets:

- 0 ms, tanks, tdpa and off: tracking RMS ≤ 1.5 mm and max ≤ 3 mm; back within 0.5 mm and 1° one
  second after the operator returns; the cube turns by the segment's angle ± 1.5°; the grip
  within ±15 % (internal forces off, the paper's first experiment), and after a squeeze that
  is undone the grip is back within ±15 %;
- the same zero-delay targets through each torque controller (``slave.controller``: the IPC,
  object stiffness), the IPC's turn allowed to come out short (``TURN_SHARE_MIN``);
- 25 ms one-way, tanks: during motion the error stays within v·RTT + 1.5 mm and the cube is
  within 1 mm of its target one second after the operator stops.

CI runs a few examples per case; ``TELEOP_TRANSPARENCY_EXAMPLES=N`` runs N. The fixed cases
are the paths of the transparency table that failed before the absolute target.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from mapping.virtual_object import minimal_rotation_vector
from teleop_app.transparency import Motion, run_motion

EXAMPLES = int(os.environ.get("TELEOP_TRANSPARENCY_EXAMPLES", "3"))
SETTINGS = settings(max_examples=EXAMPLES, deadline=None, derandomize=True,
                    phases=[Phase.explicit, Phase.generate],  # a run costs 2-4 s: no shrinking
                    suppress_health_check=[HealthCheck.too_slow])
#: Largest translation drawn: inside the walls of the default grasp on every axis but −z_m
#: (their nearest faces are about 5 mm from the start, the −z_m one 3.9 mm, where the cube
#: stops; `teleop analyze`).
MAX_TRANSLATION_M = 0.004
MAX_ANGLE_RAD = math.radians(12.0)


def unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


directions = st.tuples(*(st.floats(-1.0, 1.0) for _ in range(3))).filter(
    lambda v: np.linalg.norm(v) > 0.2).map(lambda v: unit(np.array(v)))


@st.composite
def motions(draw, max_speed: float = 0.02) -> Motion:
    """A translation, a rotation of the segment (tilt about x_m, twist about z_m, or any axis
    perpendicular to it), or both, at a random speed."""
    kind = draw(st.sampled_from(("translate", "rotate", "both")))
    translation = rotation = np.zeros(3)
    if kind in ("translate", "both"):
        translation = draw(directions) * draw(st.floats(0.0015, MAX_TRANSLATION_M))
    if kind in ("rotate", "both"):
        axis = draw(st.floats(0.0, math.pi))  # in the x–z plane of {N_m}: ⊥ the segment (y)
        rotation = np.array([math.cos(axis), 0.0, math.sin(axis)]) * draw(
            st.floats(math.radians(3.0), MAX_ANGLE_RAD))
    squeeze = draw(st.sampled_from((0.0, 0.0, 0.003, 0.006)))  # internal forces on when > 0
    return Motion(kind, tuple(translation), tuple(rotation), squeeze_m=squeeze,
                  speed_m_s=draw(st.floats(0.005, max_speed)))


def final_internal_force(r) -> float:
    return float(r.streams["slave/telemetry"][-1][1].internal_force)


def check_no_delay(r, motion: Motion, turn_share_min: float = 1.0) -> None:
    """The zero-delay targets; the cube turns at least ``turn_share_min`` of the segment's
    angle (less 1.5°) and at most the angle plus 1.5°."""
    assert r.held
    assert r.tracking_rms_m <= 1.5e-3 and r.tracking_max_m <= 3e-3, r[:4]
    assert r.return_m <= 0.5e-3 and r.return_rad <= math.radians(1.0), r[:6]
    tol = math.radians(1.5)
    assert turn_share_min * r.target_turn_rad - tol <= r.turn_rad <= r.target_turn_rad + tol, (
        r.turn_rad, r.target_turn_rad)
    if motion.squeeze_m:  # the squeeze is undone with the opening: the grip comes back
        assert abs(final_internal_force(r) / r.f_int_start_n - 1.0) <= 0.15
    else:  # rigid motion only: the grip stays (the paper's first experiment)
        assert r.grip_variation <= 0.15, r.grip_variation


@pytest.mark.parametrize("mode", ["tanks", "tdpa", "off"])
@SETTINGS
@given(motion=motions(max_speed=0.02))
def test_random_paths_without_delay(mode, motion):
    check_no_delay(run_motion(motion, mode, 0.0), motion)


#: The least share of the segment's turn the cube makes under each torque controller: the
#: IPC's coupling springs end on material points of the distal links, so the pads roll on the
#: cube and a tilt comes out short (about 77 % of a 10° tilt about x_m; docs/controllers.md).
TURN_SHARE_MIN = {"ipc": 0.7, "object_stiffness": 1.0}


@pytest.mark.parametrize("controller", sorted(TURN_SHARE_MIN))
@SETTINGS
@given(motion=motions(max_speed=0.02))
def test_random_paths_through_each_torque_controller(controller, motion):
    r = run_motion(motion, "tanks", 0.0, overrides=[f"slave.controller={controller}"])
    check_no_delay(r, motion, TURN_SHARE_MIN[controller])


@SETTINGS
@given(motion=motions(max_speed=0.02))
def test_random_paths_with_25_ms_delay_tanks(motion):
    r = run_motion(motion, "tanks", 25.0)
    assert r.held
    v = motion.speed_m_s
    assert r.lag_max_m <= v * 0.05 + 1.5e-3, (r.lag_max_m, v)
    assert r.return_m <= 1e-3, r.return_m
    if not motion.squeeze_m:
        assert r.grip_variation <= 0.3, r.grip_variation


@SETTINGS
@given(motion=motions(max_speed=0.03))
def test_random_fast_paths_keep_the_grasp_and_come_back(motion):
    r = run_motion(motion, "tanks", 0.0)
    assert r.held
    assert r.return_m <= 0.5e-3 and r.return_rad <= math.radians(1.0), r[:6]


@pytest.mark.parametrize("depth_m", [0.004, 0.006])
def test_lowering_the_cube_keeps_the_grip(depth_m):
    """Before the rendered wrench was low-passed, lowering the cube 4–6 mm at zero delay made
    the master–slave loop ring (grip varied 43–214 %, 1.4–6 mm left over). The −z_m wall of
    the default grasp now stops the cube at 3.9 mm, so both runs also hold it at the wall."""
    r = run_motion(Motion("down", translation_m=(0.0, 0.0, -depth_m)), "tanks")
    assert r.grip_variation <= 0.15 and r.return_m <= 0.5e-3, r[:9]


# --- the fixed cases that failed before (the slave summed per-cycle increments) ------------


def test_a_15_degree_tilt_turns_the_cube_15_degrees_about_the_mapped_axis():
    """Before: the cube turned 20.3° (a spurious turn about the image of the segment axis)."""
    r = run_motion(Motion("tilt", rotation_rad=(math.radians(15.0), 0.0, 0.0)), "tanks")
    assert abs(math.degrees(r.turn_rad) - 15.0) <= 1.5, math.degrees(r.turn_rad)
    assert r.rotation_error_max_rad <= math.radians(1.5)
    assert r.grip_variation <= 0.15


def test_pushing_through_the_wall_keeps_the_grasp_and_comes_back():
    """+x_m 15 mm with the walls at ≈ 5 mm: the operator is held by the wall (the target is
    held inside the reach), the grip holds and the cube comes back (before: 6.3 mm left over,
    internal force varied 89 %)."""
    r = run_motion(Motion("x15", translation_m=(0.015, 0.0, 0.0)), "tanks")
    assert r.held
    assert r.return_m <= 0.5e-3 and r.grip_variation <= 0.15, r[:9]
    assert r.rendered_sum_Nm[0] > 0.5  # the wall pushes back along x_m
    walls = r.streams["master/telemetry"][-1][1]  # the box the slave sent replaced ±40 mm
    assert 0.002 <= walls.walls_upper_Nm[0] < 0.01 and -0.03 < walls.walls_lower_Nm[0] < 0.0


def test_the_cube_moves_under_25_ms_delay():
    """+y_m 10 mm with 25 ms one-way delay: before, the cube moved 0.9 mm."""
    motion = Motion("y10", translation_m=(0.0, 0.010, 0.0))
    r = run_motion(motion, "tanks", 25.0)
    assert r.tracking_max_m < 2e-3 and r.return_m < 1e-3, r[:5]


def test_tdpa_moves_the_cube_exactly_as_the_tanks_do_without_delay():
    """Before: TDPA barely moved the cube (RMS 10.7 mm of a 15 mm move)."""
    motion = Motion("y", translation_m=(0.0, 0.008, 0.0))
    tanks, tdpa = run_motion(motion, "tanks"), run_motion(motion, "tdpa")
    assert tdpa.tracking_rms_m == pytest.approx(tanks.tracking_rms_m, abs=1e-4)
    assert tdpa.tracking_rms_m < 1.5e-3


def test_rendered_x_and_z_sums_stay_small_in_slow_rigid_motion():
    """Fig. 5b: internal forces off and a slow rigid motion, the rendered per-axis Σ|f| along
    x_m and z_m stays near zero; along z beyond the cube's weight, which the operator feels
    (m g = 0.29 N)."""
    r = run_motion(Motion("slow", translation_m=(0.003, 0.003, 0.0), speed_m_s=0.005), "tanks")
    weight = 0.03 * 9.81
    assert r.rendered_sum_Nm[0] < 0.3
    assert r.rendered_sum_Nm[2] - weight < 0.3


def test_the_minimal_rotation_has_no_component_along_the_segment():
    rng = np.random.default_rng(4)
    for _ in range(20):
        a, b = unit(rng.normal(size=3)), unit(rng.normal(size=3))
        phi = minimal_rotation_vector(a, b)
        assert abs(phi @ a) < 1e-12 and abs(phi @ b) < 1e-12
        angle = np.linalg.norm(phi)
        assert angle == pytest.approx(math.acos(np.clip(a @ b, -1, 1)), abs=1e-12)


@pytest.mark.parametrize("direction", [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1),
                                       (0, 0, -1)])
def test_pushing_into_each_wall_with_the_full_force_keeps_the_grasp(direction):
    """The operator's target 3–4 cm beyond a wall: the wall renders its full 12 N (6 N per
    thimble), the cube stops at the wall, the grasp holds and the cube comes back, and the
    grip stays within ±15 % against every wall. Before the walls kept the contact Jacobian's
    conditioning (mapping/workspace.py) the −z_m wall stood at 7.3 mm, the thumb nearly
    straight, and the estimated grip varied 28 % there (now 3.9 mm, 14 %)."""
    reach = 0.03 if direction[2] < 0 else 0.04
    motion = Motion("push", translation_m=tuple(reach * np.array(direction, float)),
                    speed_m_s=0.03)
    r = run_motion(motion, "tanks")
    m = r.streams["master/telemetry"]
    f_max = max(max(np.linalg.norm(x.f_Nm_thumb), np.linalg.norm(x.f_Nm_index)) for _, x in m)
    assert 5.5 < f_max <= 12.0  # the wall's 12 N, shared by the two thimbles
    teleop = all(x.phase == "teleop" for t, x in r.streams["slave/telemetry"] if t > 1.5)
    assert teleop and r.return_m <= 0.5e-3 and r.return_rad <= math.radians(1.0), r[:6]
    assert r.grip_variation <= 0.15, r.grip_variation
