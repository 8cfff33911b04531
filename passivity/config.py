"""Passivity layer configuration: one frozen dataclass with documented defaults (SI units).

Defaults are tuned for fingertip scale (Omega.3 masters, DLR-HIT Hand II slave) and a master
loop at 1 kHz with energy packets at f_s = 200 Hz; see docs/passivity.md for the reasoning.
Every field is a :func:`~contract.params.param` declaring its unit, range and meaning;
``mode`` is the scenario key ``passivity.mode``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from contract.params import ParamError, check_params, param, whole

#: Modes of the layer: two-layer energy tanks, time-domain passivity, or nothing.
MODES = ("tanks", "tdpa", "off")

#: Ranges: every number of the layer is finite and >= 0; shares are within [0, 1].
_NON_NEGATIVE = (0.0, None)
_FRACTION = (0.0, 1.0)


@dataclass(frozen=True)
class PassivityConfig:
    """Parameters of both sides of the passivity layer (a bad value raises ValueError)."""

    LABEL: ClassVar[str] = "passivity"

    mode: str = param("tanks", choices=MODES, key=True, help="passivity layer on both sides")
    # --- energy tanks (two-layer approach) ---
    tank_initial_j: float = param(0.05, unit="J", range=_NON_NEGATIVE, help="H(0) of each tank")
    tank_min_j: float = param(0.01, unit="J", range=_NON_NEGATIVE,
                              help="H_min: reserve a tank never plans to spend")
    tank_max_j: float = param(0.2, unit="J", range=_NON_NEGATIVE,
                              help="H_max: upper bound, the excess is dissipated")
    master_desired_j: float = param(0.05, unit="J", range=_NON_NEGATIVE,
                                    help="H_d: tank-level controller target on the master")
    master_keep_j: float = param(0.05, unit="J", range=_NON_NEGATIVE,
                                 help="master packets carry β · (H_m - master_keep_j)")
    master_lend_j: float = param(0.02, unit="J", range=_NON_NEGATIVE, help=(
        "... or β · (H_m - master_lend_j) while the slave sends none"))
    slave_keep_j: float = param(0.03, unit="J", range=_NON_NEGATIVE,
                                help="slave packets return only β · (H_s - slave_keep_j)")
    slave_lend_j: float = param(0.011, unit="J", range=_NON_NEGATIVE, help=(
        "... or β · (H_s - slave_lend_j) while the master sends none"))
    lend_max_j: float = param(5e-5, unit="J", range=_NON_NEGATIVE, help="cap of one lending packet")
    beta: float = param(0.1, range=_FRACTION, help=(
        "fraction of the excess over the keep level sent with each message"))
    packet_max_j: float = param(5e-4, unit="J", range=_NON_NEGATIVE, help=(
        "cap of one packet: bounds the energy stored in the pipe"))
    soft_band_j: float = param(0.005, unit="J", range=_NON_NEGATIVE, help=(
        "γ <= (H - H_min) / soft_band_j on both sides (0: none)"))
    tlc_damping_max_ns_per_m: float = param(25.0, unit="N·s/m", range=_NON_NEGATIVE, help=(
        "tank-level controller damping at an empty tank"))
    displacement_margin_m: float = param(1e-5, unit="m", range=_NON_NEGATIVE, help=(
        "extra displacement assumed when predicting a cost"))
    device_mass_kg: float = param(0.1, unit="kg", range=_NON_NEGATIVE, open="lo", help=(
        "lower bound of a device's moving mass (effector + finger)"))
    force_max_n: float = param(12.0, unit="N", range=_NON_NEGATIVE, open="lo", help=(
        "hard limit per fingertip (Omega.3 continuous force)"))
    latency_samples: int = param(2, range=_NON_NEGATIVE, rule=whole, help=(
        "master cycles between a force leaving and its work being booked"))
    # --- time-domain passivity (two-port, delayed channel) ---
    tdpa_initial_j: float = param(0.05, unit="J", range=_NON_NEGATIVE, help=(
        "initial storage E(0) of each side's observer W (= H(0))"))
    tdpa_velocity_floor_m_per_s: float = param(1e-3, unit="m/s", range=_NON_NEGATIVE,
                                               help="master PC inactive below this speed")
    tdpa_damping_max_ns_per_m: float = param(20.0, unit="N·s/m", range=_NON_NEGATIVE,
                                             help="master PC damping cap (Omega.3 max: 30)")
    tdpa_request_j: float = param(0.01, unit="J", range=_NON_NEGATIVE, help=(
        "a side asks for the energy its W lacks below this"))
    tdpa_lend_j: float = param(0.05, unit="J", range=_NON_NEGATIVE, help=(
        "... and lends its W above this to a remote that asks"))
    tdpa_lend_max_j: float = param(2e-4, unit="J", range=_NON_NEGATIVE,
                                   help="cap of one loan (one message)")
    tdpa_loan_share: float = param(0.5, range=_FRACTION, open="lo", help=(
        "share η of a loan the borrower receives (the rest the layer dissipates)"))
    tdpa_harvest_ns_per_m: float = param(10.0, unit="N·s/m", range=_NON_NEGATIVE,
                                         help="cap b_max of the master's harvesting damping")
    tdpa_harvest_rise_s: float = param(0.1, unit="s", range=_NON_NEGATIVE, help=(
        "time the harvesting damping takes from 0 to b_max"))
    tdpa_desired_j: float = param(0.05, unit="J", range=_NON_NEGATIVE, help=(
        "W_d: the master harvests in proportion to W below it"))
    # --- joint-level drift recovery (both active modes; off by default: the slave tracks an
    # absolute object target, mapping/object_target.py, which already recovers withheld motion)
    drift_recovery: float = param(0.0, range=_FRACTION, help=(
        "fraction of the accumulated drift requested per update"))
    drift_step_max_rad: float = param(0.002, unit="rad", range=_NON_NEGATIVE, help=(
        "cap of the recovery increment per joint, per update"))
    # --- packets ---
    seq_window: int = param(256, range=(1, None), rule=whole, help=(
        "sequence numbers remembered for duplicate rejection"))

    def __post_init__(self) -> None:
        check_params(self)
        if not self.tank_min_j < self.tank_max_j:
            raise ParamError(self, "tank_min_j", "must be below passivity.tank_max_j")
        for name in ("tank_initial_j", "master_desired_j", "master_keep_j", "master_lend_j",
                     "slave_keep_j", "slave_lend_j"):
            if not self.tank_min_j <= getattr(self, name) <= self.tank_max_j:
                raise ParamError(self, name, f"{getattr(self, name)} is outside [tank_min_j, "
                                 f"tank_max_j] = [{self.tank_min_j}, {self.tank_max_j}]")
        if not self.tdpa_request_j <= self.tdpa_lend_j:
            raise ParamError(self, "tdpa_request_j", f"{self.tdpa_request_j} is above "
                             f"passivity.tdpa_lend_j {self.tdpa_lend_j} (the sides would lend "
                             "back and forth)")
