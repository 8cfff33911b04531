"""The slave side of the passivity layer: one class per mode (port.SlavePassivity).

Port: the joint impedance τ = K (q_ref - q) - D q̇ whose reference the slave mapping moves,
summed over the joints: the spring energy each reference step injects,
ΔV = (q_ref - q)ᵀ K Δ + ½ Δᵀ K Δ, less the energy the impedance's damper D took back from
the hand (stored in the tank instead of dissipated, as in Ferraguti et al., ICRA 2013);
docs/passivity.md says why. Each class is pure state: the node calls ``step`` where its
reference step leaves the transparency layer and ``energy_out_j()`` once per ObjectFeedback.
The cycle is one compiled kernel per mode (slave_cycle.py) on the class's state
(layout.SLAVE_*); the class takes the packets (exchange.py), converts the inputs and builds
the telemetry.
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
from passivity.drift import DriftCompensator
from passivity.exchange import NoExchange, TankExchange, TdpaExchange
from passivity.layout import SLAVE, SLAVE_TANKS, SLAVE_TDPA
from passivity.packets import EnergyPacket
from passivity.port import SlaveOutput
from passivity.rows import first_nonfinite
from passivity.slave_cycle import slave_inputs, slave_off, slave_tanks, slave_tdpa
from passivity.status import Status
from passivity.tank import warn_below_zero

_NONE = np.zeros(0)  # an optional joint vector that was not given
_INPUTS = ("dq_ref_req", "q_ref", "q", "k_q")


class _Unconverted(Exception):
    """An input is not the C-contiguous float64 array the kernels take (convert, retry)."""


class _ShapeError(ValueError):
    """Inputs of different shapes (the conversion may still reshape them)."""


def _joints(a: np.ndarray | float) -> np.ndarray:
    """``a`` as a new C-contiguous float64 vector (a scalar is one value)."""
    return np.array(np.atleast_1d(np.asarray(a, dtype=np.float64)), dtype=np.float64,
                    order="C")


def _vector(name: str, a: np.ndarray | float, n: int) -> np.ndarray:
    """``a`` as n joint values (one value is broadcast)."""
    x = _joints(a)
    if x.shape != (n,):
        try:
            x = np.ascontiguousarray(np.broadcast_to(x, (n,)))
        except ValueError:
            raise ValueError(f"{name} {x.shape} does not describe the same {n} joints "
                             "as dq_ref_req") from None
    return x


class _Slave(ABC):
    """What the modes share: the step's input conversion, q_prev, the drift, the checks.

    All floats live in ``state`` (``LAYOUT``); the kernel updates it in place. The step's hot
    path hands the caller's arrays to the kernel as they are (its signature takes
    C-contiguous float64 vectors only); any other input raises TypeError before anything
    changed, and the step is repeated with the inputs converted once.
    """

    LAYOUT: ClassVar[Layout]
    #: the mode's cycle kernel (slave_cycle.SIGNATURE)
    _kernel: ClassVar[Callable[..., int]]
    #: whether the mode recovers the withheld reference (drift.py)
    _DRIFT: ClassVar[bool] = True
    config: PassivityConfig
    state: np.ndarray

    def __init__(self, config: PassivityConfig, fields: dict[str, float]) -> None:
        """fields: the state's configuration, by layout field."""
        self.config = config
        self.state = self.LAYOUT.new(values=fields)
        self._init_exchange(config.slave_keep_j, config.slave_lend_j)
        self.drift = (DriftCompensator(config.drift_recovery, config.drift_step_max_rad)
                      if self._DRIFT else None)
        self._q_prev = np.zeros(0)

    @abstractmethod
    def _init_exchange(self, keep_j: float, lend_j: float) -> None:
        """Set up the mode's energy exchange (exchange.py)."""

    @abstractmethod
    def _credit(self, packet: EnergyPacket | None) -> float:
        """The energy a packet credits to the kernel (exchange.py), J."""

    @abstractmethod
    def telemetry(self) -> dict[str, float]:
        """Values for SlaveTelemetry.passivity (all floats)."""

    @property
    def damper_j(self) -> float:
        """Energy credited from the impedance damper so far, J."""
        return float(self.state[SLAVE.damper])

    def step(self, dq_ref_req: np.ndarray, q_ref: np.ndarray, q: np.ndarray,
             k_q: np.ndarray | float, packet: EnergyPacket | None = None,
             q_min: np.ndarray | None = None, q_max: np.ndarray | None = None,
             d_q: np.ndarray | float | None = None, dt: float | None = None) -> SlaveOutput:
        """One reference update of the joint-impedance controller.

        dq_ref_req: step of the joint reference the slave mapping asks for, rad (n,);
        q_ref, q: current reference and measured joint positions, rad (n,);
        k_q: joint stiffness of the impedance τ = K (q_ref - q) - D q̇ + g(q): a scalar, a
        diagonal (n,) or a matrix (n, n), N·m/rad; packet: ``EnergyPacket.of(command)``
        (None when there is none; a repeated seq is ignored); q_min, q_max: joint range the
        reference is clipped to (the request is clipped first, so the step applied is
        exactly the one paid for); d_q, dt: diagonal joint damping D of the impedance
        (N·m·s/rad) and the time since the previous call (s): the damper took at least
        Σ D_i (q_i(k) - q_i(k-1))² / dt ≥ 0 from the hand over that interval (Cauchy–Schwarz,
        ∫ q̇² ≥ (∫ q̇)² / dt), which is booked as port input before the step is planned
        (None: no damper credit). Vectors as C-contiguous float64 arrays (others are
        converted); the cycle: slave_cycle.py.
        """
        dt_s = math.nan if dt is None else float(dt)
        try:
            return self._cycle(dq_ref_req, q_ref, q, k_q, packet, q_min, q_max, d_q, dt_s)
        except (_Unconverted, _ShapeError):
            pass
        dq_req = _joints(dq_ref_req)
        n = dq_req.shape[0]
        k = _joints(k_q) if np.ndim(k_q) else np.full(n, float(k_q))
        if dq_req.ndim != 1 or k.shape not in ((n,), (n, n)):
            raise ValueError(f"dq_ref_req {dq_req.shape} and k_q {k.shape} do not describe "
                             f"the same {n} joints")
        joints = [None if a is None else _vector(name, a, n)
                  for name, a in (("q_ref", q_ref), ("q", q), ("q_min", q_min),
                                  ("q_max", q_max), ("d_q", d_q))]
        return self._cycle(dq_req, joints[0], joints[1], k.ravel(), packet, *joints[2:], dt_s)

    def _cycle(self, dq_req: np.ndarray, q_ref: np.ndarray, q: np.ndarray, k: np.ndarray,
               packet: EnergyPacket | None, q_min: np.ndarray | None,
               q_max: np.ndarray | None, d_q: np.ndarray | None, dt: float) -> SlaveOutput:
        try:
            n = dq_req.shape[0]
        except (AttributeError, IndexError):
            raise _Unconverted from None
        if self._q_prev.shape[0] != n:
            self._q_prev = np.zeros(n)
            self.state[SLAVE.has_prev] = 0.0
        d = _NONE if d_q is None else d_q
        lo = _NONE if q_min is None else q_min
        hi = _NONE if q_max is None else q_max
        if packet is not None:  # checked before the packet is taken, so a bad cycle takes none
            try:
                status = slave_inputs(dq_req, q_ref, q, k, lo, hi, d, self.state)
            except TypeError:
                raise _Unconverted from None
            if status:
                self._check(status, (dq_req, q_ref, q, k), d, dt)
        credit = self._credit(packet)
        dq = np.empty(n)
        drift = _NONE if self.drift is None else self.drift.for_joints(n)
        try:
            status = self._kernel(dq_req, q_ref, q, k, lo, hi, d, dt, credit, self.state, drift,
                                  self._q_prev, dq)
        except TypeError:  # (only without a packet: slave_inputs took the same arrays)
            raise _Unconverted from None
        if status:
            self._check(status, (dq_req, q_ref, q, k), d, dt)
        tel = self.telemetry()
        return SlaveOutput(dq, tel["scale"], tel)

    def _check(self, status: int, inputs: tuple[np.ndarray, ...], d: np.ndarray,
               dt: float) -> None:
        """Raise for rejected inputs or damping, warn for a tank below zero (the status of
        slave_inputs or the kernel)."""
        if status == Status.NOT_FINITE:
            raise ValueError(f"{first_nonfinite(_INPUTS, *inputs)} contains NaN or inf")
        if status == Status.SHAPE:
            raise _ShapeError(f"the inputs do not describe the same {inputs[0].shape[0]} "
                              "joints")
        if status == Status.DAMPING_NOT_FINITE:
            raise ValueError("d_q contains NaN or inf")
        if status == Status.DAMPING_INVALID:
            raise ValueError(f"d_q {d} must be >= 0 (one per joint) and dt {dt} positive")
        if status == Status.BELOW_ZERO:
            warn_below_zero(self.tank.level_j)  # (only the tanks mode has one)


class SlaveTanks(TankExchange, _Slave):
    """tanks: γ times the step, the largest the tank can pay (with the damper's credit)."""

    LAYOUT = SLAVE_TANKS
    _kernel = staticmethod(slave_tanks)

    def __init__(self, config: PassivityConfig) -> None:
        c = config
        super().__init__(config, {"scale": 1.0, "soft_band": c.soft_band_j,
                                  "recovery": c.drift_recovery,
                                  "step_max": c.drift_step_max_rad})
        self._telemetry_run = SLAVE_TANKS.run(
            self.state, "monitor_out_j", "monitor_in_j", "damper", "has_prev", "scale",
            "tank_level", "tank_initial", "tank_port", "tank_sent", "tank_received",
            "tank_dissipated", "tank_min", "tank_max", "duplicates", "too_old", "drift_rad")

    def telemetry(self) -> dict[str, float]:
        """Values for SlaveTelemetry.passivity (all floats)."""
        (out_j, in_j, damper, _, scale, level, initial, port, sent, received, dissipated, _, _,
         duplicates, too_old, drift) = self._telemetry_run.tolist()
        return {"scale": scale, "port_out_j": out_j, "port_in_j": in_j, "tank_j": level,
                "tank_initial_j": initial, "port_j": port, "sent_j": sent,
                "received_j": received, "dissipated_j": dissipated, "duplicates": duplicates,
                "too_old": too_old, "drift_rad": drift, "damper_j": damper}


class SlaveTdpa(TdpaExchange, _Slave):
    """tdpa: the step slowed by the admittance PC to what the observer W allows."""

    LAYOUT = SLAVE_TDPA
    _kernel = staticmethod(slave_tdpa)

    def __init__(self, config: PassivityConfig) -> None:
        c = config
        super().__init__(config, {"scale": 1.0, "recovery": c.drift_recovery,
                                  "step_max": c.drift_step_max_rad})
        self._telemetry_run = SLAVE_TDPA.run(self.state, "monitor_out_j", "monitor_in_j",
                                             "damper", "has_prev", "scale", "drift_rad")

    def telemetry(self) -> dict[str, float]:
        """Values for SlaveTelemetry.passivity (all floats)."""
        out_j, in_j, damper, _, scale, drift = self._telemetry_run.tolist()
        return {"scale": scale, "port_out_j": out_j, "port_in_j": in_j,
                **self._observer_telemetry(), "drift_rad": drift, "damper_j": damper}


class SlaveOff(NoExchange, _Slave):
    """off: the step within the joint range; the port energy is observed."""

    LAYOUT = SLAVE
    _kernel = staticmethod(slave_off)
    _DRIFT = False

    def __init__(self, config: PassivityConfig) -> None:
        super().__init__(config, {})
        self._telemetry_run = SLAVE.run(self.state, "monitor_out_j", "monitor_in_j", "damper")

    def telemetry(self) -> dict[str, float]:
        """Values for SlaveTelemetry.passivity (all floats; γ is 1, no drift)."""
        out_j, in_j, damper = self._telemetry_run.tolist()
        return {"scale": 1.0, "port_out_j": out_j, "port_in_j": in_j, "drift_rad": 0.0,
                "damper_j": damper}


@warms
def _warm_up() -> None:
    """Each mode's cycle kernel once, on scratch state of a default configuration."""
    joints = np.zeros(2)
    for mode in (SlaveTanks, SlaveTdpa, SlaveOff):
        mode._kernel(joints, joints, joints, joints, _NONE, _NONE, _NONE, 1.0, 0.0,
                     mode(PassivityConfig()).state, np.zeros(2), np.zeros(2), np.empty(2))
