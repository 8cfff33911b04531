"""The master side of the passivity layer: one class per mode (port.MasterPassivity).

Port: the fingertip forces rendered on the devices and the measured fingertip motion, summed
over both fingers, ΔE = Σ_i f_i(k-1)ᵀ (p_i(k) - p_i(k-1)) (ports.py). Each class is pure
state: the station calls ``step`` where its forces leave the transparency layer and
``energy_out_j()`` once per ObjectCommand. The cycle is one compiled kernel per mode
(master_cycle.py) on the class's state (layout.MASTER_*); the class takes the packets
(exchange.py), converts the inputs and builds the telemetry.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import ClassVar

import numpy as np

from mapping.jit import warms
from mapping.layout import Layout
from passivity.config import PassivityConfig
from passivity.exchange import NoExchange, TankExchange, TdpaExchange
from passivity.layout import MASTER, MASTER_TANKS, MASTER_TDPA
from passivity.master_cycle import (
    F_PREV,
    P_PREV,
    master_inputs,
    master_off,
    master_tanks,
    master_tdpa,
)
from passivity.packets import EnergyPacket
from passivity.port import MasterOutput
from passivity.rows import RowsLike, as_rows, first_nonfinite
from passivity.status import Status
from passivity.tank import warn_below_zero

_INPUTS = ("f_req_Nm", "p_Nm", "v_Nm", "f_held_Nm")


class _Unconverted(Exception):
    """An input is not the C-contiguous float64 array the kernels take (convert, retry)."""


class _ShapeError(ValueError):
    """Inputs of different shapes (the conversion may still reshape them)."""


class _Master(ABC):
    """What the modes share: the step's input conversion, the kernel memory, the checks.

    All floats live in ``state`` (``LAYOUT``); the kernel updates it in place. The step's hot
    path hands the caller's arrays to the kernel as they are (its signature takes
    C-contiguous float64 arrays only); any other input raises TypeError before anything
    changed, and the step is repeated with the inputs converted once.
    """

    LAYOUT: ClassVar[Layout]
    #: the mode's cycle kernel (master_cycle.SIGNATURE)
    _kernel: ClassVar[Callable[..., int]]
    config: PassivityConfig
    state: np.ndarray

    def __init__(self, config: PassivityConfig, fields: dict[str, float],
                 tail_size: int = 0) -> None:
        """fields: the state's configuration, by layout field."""
        self.config = config
        self.state = self.LAYOUT.new(tail_size, fields)
        self._init_exchange(config.master_keep_j, config.master_lend_j)
        self._shape: tuple[int, ...] = ()
        self._mem = np.zeros((5, 0, 0))  # kernel memory per row (master_cycle.py)
        self._f_prev = self._mem[F_PREV]

    @abstractmethod
    def _init_exchange(self, keep_j: float, lend_j: float) -> None:
        """Set up the mode's energy exchange (exchange.py)."""

    @abstractmethod
    def _credit(self, packet: EnergyPacket | None) -> float:
        """The energy a packet credits to the kernel (exchange.py), J."""

    @abstractmethod
    def telemetry(self) -> dict[str, float]:
        """Values for MasterTelemetry.passivity (all floats)."""

    def step(self, f_req_Nm: RowsLike, p_Nm: RowsLike, v_Nm: RowsLike, dt: float,
             packet: EnergyPacket | None = None,
             f_held_Nm: RowsLike | None = None) -> MasterOutput:
        """One master cycle (rows as C-contiguous float64 arrays; others are converted).

        f_req_Nm: forces requested by the transparency layer, one row per fingertip, N;
        p_Nm, v_Nm: measured fingertip positions (m) and velocities (m/s), same shape;
        dt: time since the previous call, s; packet: ``EnergyPacket.of(feedback)`` every cycle
        (None when there is none; a repeated seq is ignored);
        f_held_Nm: the force each device really rendered while moving to p_Nm
        (DeviceState.f_Nm); None books this layer's own last output instead.
        Port energy, tank, γ and plans: master_cycle.py.
        """
        if not dt > 0.0:
            raise ValueError(f"dt {dt} must be positive")
        try:
            return self._cycle(f_req_Nm, p_Nm, v_Nm, float(dt), packet, f_held_Nm)
        except (_Unconverted, _ShapeError):
            pass
        p = as_rows("p_Nm", p_Nm)
        f_held = None if f_held_Nm is None else as_rows("f_held_Nm", f_held_Nm)
        if f_held is not None and f_held.shape != p.shape:
            f_held = f_held.reshape(p.shape)
        return self._cycle(as_rows("f_req_Nm", f_req_Nm), p, as_rows("v_Nm", v_Nm), float(dt),
                           packet, f_held)

    def _cycle(self, f_req: np.ndarray, p: np.ndarray, v: np.ndarray, dt: float,
               packet: EnergyPacket | None, f_held_Nm: np.ndarray | None) -> MasterOutput:
        try:
            shape = p.shape
        except AttributeError:
            raise _Unconverted from None
        if shape != self._shape:  # first call (or new rows): no motion, no force before
            self._shape = shape
            self._mem = np.zeros((5, *shape))
            self._mem[P_PREV] = p
            self._f_prev = self._mem[F_PREV]
        f_held = self._f_prev if f_held_Nm is None else f_held_Nm
        credit = 0.0
        if packet is not None:  # checked before the packet is taken, so a bad cycle takes none
            try:
                status = master_inputs(f_req, p, v, f_held)
            except TypeError:
                raise _Unconverted from None
            if status:
                self._check(status, f_req, p, v, f_held)
            credit = self._credit(packet)
        f = np.empty(shape)
        try:
            status = self._kernel(f_req, p, v, f_held, dt, credit, self._mem, self.state, f)
        except TypeError:  # (only without a packet: master_inputs took the same arrays)
            raise _Unconverted from None
        if status:
            self._check(status, f_req, p, v, f_held)
        tel = self.telemetry()
        return MasterOutput(f, tel["damping_ns_per_m"], tel["scale"], tel)

    def _check(self, status: int, f_req: np.ndarray, p: np.ndarray, v: np.ndarray,
               f_held: np.ndarray) -> None:
        """Raise for rejected inputs or port energy, warn for a tank below zero (the status
        of master_inputs or the kernel)."""
        if status == Status.NOT_FINITE:
            name = first_nonfinite(_INPUTS, f_req, p, v, f_held)
            raise ValueError(f"{name} contains NaN or inf")
        if status == Status.SHAPE:
            raise _ShapeError(f"f_req_Nm {f_req.shape}, p_Nm {p.shape}, v_Nm {v.shape} and "
                              "f_held_Nm must have the same shape")
        if status == Status.PORT_NOT_FINITE:
            raise ValueError("port energy is not finite")
        if status == Status.BELOW_ZERO:
            warn_below_zero(self.tank.level_j)  # (only the tanks mode has one)


class MasterTanks(TankExchange, _Master):
    """tanks: γ f_req + the tank-level controller's damping, within what the tank can pay."""

    LAYOUT = MASTER_TANKS
    _kernel = staticmethod(master_tanks)

    def __init__(self, config: PassivityConfig) -> None:
        c = config
        # the plans: predicted costs of the forces still on their way to the devices
        super().__init__(config, {
            "scale": 1.0, "f_max": c.force_max_n, "mass": c.device_mass_kg,
            "margin": c.displacement_margin_m, "tlc_max": c.tlc_damping_max_ns_per_m,
            "desired": c.master_desired_j, "soft_band": c.soft_band_j,
        }, tail_size=max(1, int(c.latency_samples)))
        self._telemetry_run = MASTER_TANKS.run(
            self.state, "monitor_out_j", "monitor_in_j", "f_max", "scale", "tank_level",
            "tank_initial", "tank_port", "tank_sent", "tank_received", "tank_dissipated",
            "tank_min", "tank_max", "duplicates", "too_old", "damping")

    def _reserved_j(self) -> float:
        return float(self.state[MASTER_TANKS.reserved])

    def telemetry(self) -> dict[str, float]:
        """Values for MasterTelemetry.passivity (all floats)."""
        (out_j, in_j, _, scale, level, initial, port, sent, received, dissipated, _, _,
         duplicates, too_old, damping) = self._telemetry_run.tolist()
        return {"scale": scale, "port_out_j": out_j, "port_in_j": in_j, "tank_j": level,
                "tank_initial_j": initial, "port_j": port, "sent_j": sent,
                "received_j": received, "dissipated_j": dissipated, "duplicates": duplicates,
                "too_old": too_old, "damping_ns_per_m": damping}


class MasterTdpa(TdpaExchange, _Master):
    """tdpa: the limited request, with the impedance PC's and the harvesting damping."""

    LAYOUT = MASTER_TDPA
    _kernel = staticmethod(master_tdpa)

    def __init__(self, config: PassivityConfig) -> None:
        c = config
        super().__init__(config, {
            "f_max": c.force_max_n, "v_floor": c.tdpa_velocity_floor_m_per_s,
            "alpha_max": c.tdpa_damping_max_ns_per_m, "harvest_max": c.tdpa_harvest_ns_per_m,
            "harvest_rise": c.tdpa_harvest_rise_s,
            # no lending: harvest whenever the slave needs energy
            "lend_level": c.tdpa_lend_j if c.tdpa_lend_max_j > 0.0 else math.inf,
            "harvest_desired": c.tdpa_desired_j, "request_level": c.tdpa_request_j,
            "soft_band": c.soft_band_j,
        })
        self._telemetry_run = MASTER_TDPA.run(self.state, "monitor_out_j", "monitor_in_j",
                                              "f_max", "damping", "harvest")

    def telemetry(self) -> dict[str, float]:
        """Values for MasterTelemetry.passivity (all floats; γ is 1)."""
        out_j, in_j, _, damping, harvest = self._telemetry_run.tolist()
        return {"scale": 1.0, "port_out_j": out_j, "port_in_j": in_j,
                **self._observer_telemetry(), "harvest_ns_per_m": harvest,
                "damping_ns_per_m": damping}


class MasterOff(NoExchange, _Master):
    """off: the request, each row within the hard limit; the port energy is observed."""

    LAYOUT = MASTER
    _kernel = staticmethod(master_off)

    def __init__(self, config: PassivityConfig) -> None:
        super().__init__(config, {"f_max": config.force_max_n})
        self._telemetry_run = MASTER.run(self.state, "monitor_out_j", "monitor_in_j")

    def telemetry(self) -> dict[str, float]:
        """Values for MasterTelemetry.passivity (all floats; γ is 1, no damping)."""
        out_j, in_j = self._telemetry_run.tolist()
        return {"scale": 1.0, "port_out_j": out_j, "port_in_j": in_j, "damping_ns_per_m": 0.0}


@warms
def _warm_up() -> None:
    """Each mode's cycle kernel once, on scratch state of a default configuration."""
    rows = np.zeros((2, 3))
    for mode in (MasterTanks, MasterTdpa, MasterOff):
        mode._kernel(rows, rows, rows, rows, 1e-3, 0.0, np.zeros((5, 2, 3)),
                     mode(PassivityConfig()).state, np.empty((2, 3)))
